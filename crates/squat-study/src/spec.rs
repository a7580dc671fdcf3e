//! What a study varies: grids (`--grid KEY=a..b:n`, `log(a..b):n`, `[1,2,5]`,
//! `[integrator,quadrotor]`) and distributions (`--vary KEY=uniform(a,b)`, `normal(μ,σ)`,
//! `choice(x,y,…)`, with vector forms such as `normal([0,0,0],[0.3,0.3,0.1])`).
//!
//! Every value ends up as the text of a `--set KEY=VALUE` override, so a grid cell or a
//! sampled flight is exactly the flight `squat run --set KEY=VALUE …` flies. Numbers are
//! written as integers when they are whole (`100`, which TOML reads as an integer and the
//! scenario accepts for a float key as well as for an integer key such as
//! `world.random_forest.seed`) and in Rust's shortest round-trip form otherwise (`0.1`,
//! `1e-7`), so the CSV holds the exact value that was flown.

use super::limits::{MAX_GRID_POINTS, MAX_LIST_ITEMS};
use squat_core::world::SplitMix64;

/// One value a grid takes: the `--set` text, and the number it is (for plots) if any.
#[derive(Clone, Debug, PartialEq)]
pub struct GridValue {
    /// The VALUE of `--set KEY=VALUE`.
    pub text: String,
    /// The value as a number, when it is one.
    pub num: Option<f64>,
}

/// How a grid's points are spaced (plots draw a log axis for `Log`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spacing {
    /// `a..b:n`.
    Linear,
    /// `log(a..b):n`.
    Log,
    /// `[x, y, …]`.
    List,
}

/// `--grid KEY=SPEC`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Dotted scenario key.
    pub key: String,
    /// The points, in order.
    pub values: Vec<GridValue>,
    /// How they were given.
    pub spacing: Spacing,
}

/// A distribution of `--vary KEY=DIST`.
#[derive(Clone, Debug, PartialEq)]
pub enum Distribution {
    /// Uniform in `[lo, hi)` per component.
    Uniform {
        /// Lower ends.
        lo: Vec<f64>,
        /// Upper ends.
        hi: Vec<f64>,
    },
    /// Normal per component.
    Normal {
        /// Means.
        mean: Vec<f64>,
        /// Standard deviations (≥ 0).
        sd: Vec<f64>,
    },
    /// One of the listed `--set` values, equally likely.
    Choice(Vec<GridValue>),
}

/// `--vary KEY=DIST`.
#[derive(Clone, Debug, PartialEq)]
pub struct Vary {
    /// Dotted scenario key.
    pub key: String,
    /// Whether the key takes a vector (`[…]` parameters): the value is written `[a, b, c]`.
    pub vector: bool,
    /// The distribution.
    pub dist: Distribution,
}

/// A sampled value: the `--set` text and its numeric components (one per CSV column).
#[derive(Clone, Debug, PartialEq)]
pub struct Sampled {
    /// The VALUE of `--set KEY=VALUE`.
    pub text: String,
    /// Numeric components (empty for a `choice`, whose text is its column).
    pub components: Vec<f64>,
}

/// The `--set` text of a number: whole numbers as integers, others in shortest round-trip
/// form. Non-finite numbers are refused earlier, never formatted.
pub fn format_number(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() <= MAX_EXACT_INTEGER {
        format!("{}", x as i64)
    } else {
        format!("{x:?}")
    }
}

/// 2^53: every whole number up to it is exact in a 64-bit float.
pub const MAX_EXACT_INTEGER: f64 = 9_007_199_254_740_992.0;

fn parse_finite(s: &str, what: &str) -> Result<f64, String> {
    let s = s.trim();
    let x: f64 = s
        .parse()
        .map_err(|_| format!("{what} `{s}` is not a number"))?;
    if x.is_finite() {
        Ok(x)
    } else {
        Err(format!("{what} `{s}` is not finite"))
    }
}

/// Split `KEY=SPEC`, checking the key is a dotted path.
fn split_key(arg: &str) -> Result<(String, &str), String> {
    let (key, spec) = arg
        .split_once('=')
        .ok_or_else(|| "expected KEY=SPEC, e.g. controller.kp=10..200:20".to_string())?;
    let key = key.trim();
    if key.is_empty()
        || key.split('.').any(|p| {
            p.is_empty()
                || !p
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        })
    {
        return Err(format!("`{key}` is not a dotted scenario key"));
    }
    Ok((key.to_string(), spec.trim()))
}

/// Split a comma-separated list at the top level (commas inside `[]`, `()`, `{}` or quotes
/// belong to the item).
fn split_top(s: &str) -> Result<Vec<&str>, String> {
    let mut items = Vec::new();
    let mut depth = 0i32;
    let mut quote: Option<char> = None;
    let mut start = 0;
    for (i, c) in s.char_indices() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => {}
            None => match c {
                '"' | '\'' => quote = Some(c),
                '[' | '(' | '{' => depth += 1,
                ']' | ')' | '}' => {
                    depth -= 1;
                    if depth < 0 {
                        return Err(format!("unbalanced `{c}` in `{s}`"));
                    }
                }
                ',' if depth == 0 => {
                    items.push(s[start..i].trim());
                    start = i + 1;
                }
                _ => {}
            },
        }
    }
    if depth != 0 || quote.is_some() {
        return Err(format!("unbalanced brackets or quotes in `{s}`"));
    }
    let last = s[start..].trim();
    if !last.is_empty() || !items.is_empty() {
        items.push(last);
    }
    if items.iter().any(|i| i.is_empty()) {
        return Err(format!("empty item in `{s}`"));
    }
    if items.len() > MAX_LIST_ITEMS {
        return Err(format!(
            "{} items; at most {MAX_LIST_ITEMS} are allowed",
            items.len()
        ));
    }
    Ok(items)
}

/// A list item as a grid value: numbers are normalised, anything else is kept as written
/// (a bare word such as `quadrotor` is taken as a string, like `--set`).
fn list_value(item: &str) -> Result<GridValue, String> {
    // A whole number as written stays that integer (exact up to the 64 bits of a TOML
    // integer; 2^53 + 1 would otherwise become the float 9007199254740992.0). Past them a
    // TOML integer cannot hold it: refused, not rounded.
    let digits = item.strip_prefix(['-', '+']).unwrap_or(item);
    if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
        return match item.parse::<i64>() {
            Ok(i) => Ok(GridValue {
                text: i.to_string(),
                num: Some(i as f64),
            }),
            Err(_) => Err(format!(
                "`{item}` is past the range of a 64-bit integer (±9223372036854775807; write a float as `1e20`)"
            )),
        };
    }
    match item.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(GridValue {
            text: format_number(x),
            num: Some(x),
        }),
        Ok(_) => Err(format!("`{item}` is not finite")),
        Err(_) => Ok(GridValue {
            text: item.to_string(),
            num: None,
        }),
    }
}

fn parse_range(spec: &str, log: bool) -> Result<Vec<f64>, String> {
    let (range, n) = spec
        .rsplit_once(':')
        .ok_or_else(|| format!("`{spec}`: expected a..b:n (n points)"))?;
    let (a, b) = range
        .split_once("..")
        .ok_or_else(|| format!("`{range}`: expected a..b"))?;
    let a = parse_finite(a, "range start")?;
    let b = parse_finite(b, "range end")?;

    let n: usize = n
        .trim()
        .parse()
        .map_err(|_| format!("`{}` is not a number of points", n.trim()))?;
    if n < 2 {
        return Err(format!(
            "{n} point(s): a range needs n ≥ 2 (use a list `[x]` for one value)"
        ));
    }
    if n > MAX_GRID_POINTS {
        return Err(format!(
            "{n} points; at most {MAX_GRID_POINTS} per grid are allowed"
        ));
    }
    if a >= b {
        return Err(format!("range start {a} must be below its end {b}"));
    }
    if !(b - a).is_finite() {
        return Err(format!(
            "range {a}..{b}: its width overflows a 64-bit float; narrow the range"
        ));
    }
    if log && a <= 0.0 {
        return Err(format!("a log range needs a start > 0, got {a}"));
    }
    let last = (n - 1) as f64;
    let points: Vec<f64> = (0..n)
        .map(|i| {
            if i == n - 1 {
                b
            } else if log {
                (a.ln() + (b.ln() - a.ln()) * i as f64 / last).exp()
            } else {
                // (b − a)·i is exact for whole numbers, so `0..99:100` gives 0, 1, …, 99;
                // where it overflows (`0..1e308:4`) the fraction is taken first.
                let step = (b - a) * i as f64;
                if step.is_finite() {
                    a + step / last
                } else {
                    a + (b - a) * (i as f64 / last)
                }
            }
        })
        .collect();
    // A range narrower than its points (`-5e-324..0:3`) would repeat a flight.
    if points.windows(2).any(|w| w[0] >= w[1]) {
        return Err(format!(
            "range {a}..{b} is too narrow for {n} distinct points in a 64-bit float; use fewer points or a wider range"
        ));
    }
    Ok(points)
}

impl Grid {
    /// Parse the argument of `--grid` (`KEY=a..b:n`, `KEY=log(a..b):n`, `KEY=[x,y,…]`).
    pub fn parse(arg: &str) -> Result<Grid, String> {
        let (key, spec) = split_key(arg)?;
        let (values, spacing) = if let Some(rest) = spec.strip_prefix("log(") {
            let (inner, tail) = rest
                .split_once(')')
                .ok_or_else(|| format!("`{spec}`: expected log(a..b):n"))?;
            let n = tail
                .strip_prefix(':')
                .ok_or_else(|| format!("`{spec}`: expected log(a..b):n"))?;
            let v = parse_range(&format!("{inner}:{n}"), true)?;
            (v, Spacing::Log)
        } else if spec.starts_with('[') {
            let inner = spec
                .strip_prefix('[')
                .and_then(|s| s.strip_suffix(']'))
                .ok_or_else(|| format!("`{spec}`: a list must end with `]`"))?;
            let items = split_top(inner)?;
            if items.is_empty() {
                return Err("an empty list".into());
            }
            let values = items
                .iter()
                .map(|i| list_value(i))
                .collect::<Result<Vec<_>, _>>()?;
            return Ok(Grid {
                key,
                values,
                spacing: Spacing::List,
            });
        } else {
            (parse_range(spec, false)?, Spacing::Linear)
        };
        Ok(Grid {
            key,
            values: values
                .into_iter()
                .map(|x| GridValue {
                    text: format_number(x),
                    num: Some(x),
                })
                .collect(),
            spacing,
        })
    }

    /// Whether every value is a number.
    pub fn is_numeric(&self) -> bool {
        self.values.iter().all(|v| v.num.is_some())
    }
}

/// A scalar `x` or a vector `[x, y, z]` of finite numbers.
fn parse_numbers(s: &str) -> Result<(Vec<f64>, bool), String> {
    if let Some(inner) = s.strip_prefix('[') {
        let inner = inner
            .strip_suffix(']')
            .ok_or_else(|| format!("`{s}`: a vector must end with `]`"))?;
        let items = split_top(inner)?;
        if items.is_empty() {
            return Err(format!("`{s}`: an empty vector"));
        }
        let v = items
            .iter()
            .map(|i| parse_finite(i, "component"))
            .collect::<Result<Vec<_>, _>>()?;
        Ok((v, true))
    } else {
        Ok((vec![parse_finite(s, "parameter")?], false))
    }
}

impl Vary {
    /// Parse the argument of `--vary` (`KEY=uniform(a,b)`, `KEY=normal(μ,σ)`,
    /// `KEY=choice(x,y,…)`; vectors `[…]` for vector keys).
    pub fn parse(arg: &str) -> Result<Vary, String> {
        let (key, spec) = split_key(arg)?;
        let (name, rest) = spec.split_once('(').ok_or_else(|| {
            format!("`{spec}`: expected uniform(a,b), normal(mean,sd) or choice(x,y,…)")
        })?;
        let inner = rest
            .strip_suffix(')')
            .ok_or_else(|| format!("`{spec}`: missing the closing `)`"))?;
        let args = split_top(inner)?;
        let name = name.trim();
        let pair = |what: &str| -> Result<(Vec<f64>, Vec<f64>, bool), String> {
            if args.len() != 2 {
                return Err(format!(
                    "{name}(…) takes two parameters ({what}), got {}",
                    args.len()
                ));
            }
            let (a, va) = parse_numbers(args[0])?;
            let (b, vb) = parse_numbers(args[1])?;
            if va != vb || a.len() != b.len() {
                return Err(format!(
                    "{name}(…): both parameters must be numbers or vectors of one length"
                ));
            }
            Ok((a, b, va))
        };
        let (dist, vector) = match name {
            "uniform" => {
                let (lo, hi, vector) = pair("low, high")?;
                if let Some((l, h)) = lo.iter().zip(&hi).find(|(l, h)| l >= h) {
                    return Err(format!("uniform(…): low {l} must be below high {h}"));
                }
                // A draw is lo + u (hi − lo): a width that overflows draws only infinities.
                if let Some((l, h)) = lo.iter().zip(&hi).find(|(l, h)| !(**h - **l).is_finite()) {
                    return Err(format!(
                        "uniform({l}, {h}): the width overflows a 64-bit float; narrow the range"
                    ));
                }
                (Distribution::Uniform { lo, hi }, vector)
            }
            "normal" => {
                let (mean, sd, vector) = pair("mean, standard deviation")?;
                if let Some(s) = sd.iter().find(|s| **s < 0.0) {
                    return Err(format!("normal(…): standard deviation {s} is negative"));
                }
                // The draws reach about 8.6 standard deviations (Box–Muller on 53-bit
                // uniforms): those must stay finite.
                if let Some((m, s)) = mean
                    .iter()
                    .zip(&sd)
                    .find(|(m, s)| !(m.abs() + MAX_NORMAL_SIGMAS * **s).is_finite())
                {
                    return Err(format!(
                        "normal({m}, {s}): draws up to {MAX_NORMAL_SIGMAS} standard deviations away overflow a 64-bit float"
                    ));
                }
                (Distribution::Normal { mean, sd }, vector)
            }
            "choice" => {
                if args.is_empty() {
                    return Err("choice() needs at least one value".into());
                }
                let values = args
                    .iter()
                    .map(|a| list_value(a))
                    .collect::<Result<Vec<_>, _>>()?;
                (Distribution::Choice(values), false)
            }
            other => {
                return Err(format!(
                    "unknown distribution `{other}` (uniform, normal or choice)"
                ));
            }
        };
        Ok(Vary { key, vector, dist })
    }

    /// Names of the CSV columns this parameter fills: the key, or `key.0`, `key.1`, … for
    /// vectors (the dotted indices `--set` uses).
    pub fn columns(&self) -> Vec<String> {
        match &self.dist {
            Distribution::Uniform { lo: v, .. } | Distribution::Normal { mean: v, .. }
                if self.vector =>
            {
                (0..v.len()).map(|i| format!("{}.{i}", self.key)).collect()
            }
            _ => vec![self.key.clone()],
        }
    }

    /// Whether the distribution yields non-whole numbers (refused for integer keys).
    pub fn is_continuous(&self) -> bool {
        !matches!(self.dist, Distribution::Choice(_))
    }

    /// Draw one value.
    pub fn sample(&self, rng: &mut SplitMix64) -> Sampled {
        let numbers = |v: Vec<f64>| {
            let text = if self.vector {
                let parts: Vec<String> = v.iter().map(|x| format_number(*x)).collect();
                format!("[{}]", parts.join(", "))
            } else {
                format_number(v[0])
            };
            Sampled {
                text,
                components: v,
            }
        };
        match &self.dist {
            Distribution::Uniform { lo, hi } => numbers(
                lo.iter()
                    .zip(hi)
                    .map(|(l, h)| rng.uniform(*l, *h))
                    .collect(),
            ),
            Distribution::Normal { mean, sd } => numbers(
                mean.iter()
                    .zip(sd)
                    .map(|(m, s)| m + s * standard_normal(rng))
                    .collect(),
            ),
            Distribution::Choice(values) => {
                let i = ((rng.unit() * values.len() as f64) as usize).min(values.len() - 1);
                Sampled {
                    text: values[i].text.clone(),
                    components: Vec::new(),
                }
            }
        }
    }
}

/// How far (in standard deviations) a normal draw of [`standard_normal`] can land:
/// √(−2 ln 2⁻⁵³) ≈ 8.6, rounded up.
pub const MAX_NORMAL_SIGMAS: f64 = 9.0;

/// A standard normal draw (Box–Muller, one of the pair; `1 − u` keeps the log finite).
pub fn standard_normal(rng: &mut SplitMix64) -> f64 {
    let u1 = 1.0 - rng.unit();
    let u2 = rng.unit();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The generator of Monte Carlo sample `sample` of a study seeded with `seed`: a pure
/// function of the two, so a sample's draws are the same in every grid point (common random
/// numbers: cells differ by their gains, not by their luck), on every shard and every run.
pub fn sample_rng(seed: u64, sample: u64) -> SplitMix64 {
    let mut mix = SplitMix64::new(seed);
    let a = mix.next_u64();
    let mut mix = SplitMix64::new(a ^ sample.wrapping_mul(0xD1B5_4A32_D192_ED03));
    SplitMix64::new(mix.next_u64())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn texts(g: &Grid) -> Vec<&str> {
        g.values.iter().map(|v| v.text.as_str()).collect()
    }

    #[test]
    fn linear_log_and_list_grids() {
        let g = Grid::parse("controller.lambda=10..200:20").unwrap();
        assert_eq!(g.key, "controller.lambda");
        assert_eq!(g.values.len(), 20);
        assert_eq!(g.values[0].num, Some(10.0));
        assert_eq!(g.values[19].num, Some(200.0));
        assert_eq!(g.values[1].text, "20");
        let seeds = Grid::parse("world.random_forest.seed=0..99:100").unwrap();
        let want: Vec<String> = (0..100).map(|i| i.to_string()).collect();
        assert_eq!(texts(&seeds), want);
        let l = Grid::parse("controller.k=log(1..1000):4").unwrap();
        assert_eq!(l.spacing, Spacing::Log);
        let nums: Vec<f64> = l.values.iter().map(|v| v.num.unwrap()).collect();
        for (x, want) in nums.iter().zip([1.0, 10.0, 100.0, 1000.0]) {
            assert!((x - want).abs() < 1e-9 * want, "{x} vs {want}");
        }
        assert_eq!(l.values[3].text, "1000");
        let list = Grid::parse("controller.kp=[1, 2.5,5]").unwrap();
        assert_eq!(texts(&list), ["1", "2.5", "5"]);
        let s = Grid::parse("planner.model=[integrator,quadrotor]").unwrap();
        assert_eq!(texts(&s), ["integrator", "quadrotor"]);
        assert!(!s.is_numeric());
        let v = Grid::parse("sim.wind=[[0,0,0],[0.5, 0, 0]]").unwrap();
        assert_eq!(texts(&v), ["[0,0,0]", "[0.5, 0, 0]"]);
        let f = Grid::parse("sim.model_error=-0.1..0.1:3").unwrap();
        assert_eq!(texts(&f), ["-0.1", "0", "0.1"]);
    }

    #[test]
    fn bad_grids_say_what_is_wrong() {
        for (arg, needle) in [
            ("controller.kp", "KEY=SPEC"),
            ("=1..2:3", "dotted"),
            ("controller..kp=1..2:3", "dotted"),
            ("controller.kp=5..1:3", "below"),
            ("controller.kp=1..5:1", "n ≥ 2"),
            ("controller.kp=1..5:x", "number of points"),
            ("controller.kp=1..5", "a..b:n"),
            ("controller.kp=a..5:3", "not a number"),
            ("controller.kp=1..inf:3", "not finite"),
            ("controller.kp=log(0..5):3", "start > 0"),
            ("controller.kp=log(1..5:3", "log(a..b):n"),
            ("controller.kp=1..5:1000000000", "at most"),
            ("controller.kp=[1,2", "end with"),
            ("controller.kp=[]", "empty"),
            ("controller.kp=[1,,2]", "empty item"),
            ("controller.kp=[nan]", "not finite"),
        ] {
            let e = Grid::parse(arg).unwrap_err();
            assert!(e.contains(needle), "{arg}: {e}");
        }
    }

    #[test]
    fn distributions_parse_and_refuse() {
        let u = Vary::parse("sim.model_error=uniform(-0.1,0.1)").unwrap();
        assert_eq!(u.columns(), ["sim.model_error"]);
        let n = Vary::parse("sim.wind=normal([0,0,0],[0.3,0.3,0.1])").unwrap();
        assert!(n.vector);
        assert_eq!(n.columns(), ["sim.wind.0", "sim.wind.1", "sim.wind.2"]);
        let c = Vary::parse("planner.model=choice(integrator, quadrotor)").unwrap();
        assert!(!c.is_continuous());
        for (arg, needle) in [
            ("sim.model_error=uniform(0.1,-0.1)", "below"),
            ("sim.model_error=uniform(0.1)", "two parameters"),
            ("sim.model_error=normal(0,-1)", "negative"),
            ("sim.wind=normal([0,0,0],[1,1])", "one length"),
            ("sim.wind=normal([0,0,0],1)", "one length"),
            ("sim.model_error=gauss(0,1)", "unknown distribution"),
            ("sim.model_error=uniform(0,1", "closing"),
            ("sim.model_error=0.1", "expected uniform"),
            ("sim.model_error=choice()", "at least one"),
            ("sim.model_error=uniform(0,x)", "not a number"),
            ("controller.kd=uniform(-1e308,1e308)", "overflows"),
            ("controller.kd=normal(1e308,1e307)", "overflow"),
            (
                "sim.wind=uniform([0,0,-1.7e308],[1,1,1.7e308])",
                "overflows",
            ),
        ] {
            let e = Vary::parse(arg).unwrap_err();
            assert!(e.contains(needle), "{arg}: {e}");
        }
    }

    #[test]
    fn samples_follow_their_distributions_and_are_seeded() {
        let u = Vary::parse("a.b=uniform(-0.1,0.1)").unwrap();
        let n = Vary::parse("a.w=normal([1,0],[0.5,2])").unwrap();
        let draws = 20_000;
        let (mut su, mut sn0, mut sn1, mut sq1) = (0.0, 0.0, 0.0, 0.0);
        for s in 0..draws {
            let mut rng = sample_rng(7, s);
            let x = u.sample(&mut rng).components[0];
            assert!((-0.1..0.1).contains(&x));
            su += x;
            let w = n.sample(&mut rng);
            assert!(w.text.starts_with('['));
            sn0 += w.components[0];
            sn1 += w.components[1];
            sq1 += w.components[1] * w.components[1];
        }
        let d = draws as f64;
        // Means within ~5 standard errors.
        assert!((su / d).abs() < 5.0 * 0.0577 / d.sqrt());
        assert!((sn0 / d - 1.0).abs() < 5.0 * 0.5 / d.sqrt());
        let sd1 = (sq1 / d - (sn1 / d).powi(2)).sqrt();
        assert!((sd1 - 2.0).abs() < 0.05, "sd {sd1}");
        // Same (seed, sample): same draw; another seed: another draw.
        let a = u.sample(&mut sample_rng(1, 5));
        assert_eq!(a, u.sample(&mut sample_rng(1, 5)));
        assert_ne!(a, u.sample(&mut sample_rng(2, 5)));
        assert_ne!(a, u.sample(&mut sample_rng(1, 6)));
        let c = Vary::parse("k=choice(1,2,3)").unwrap();
        let mut seen = [0usize; 3];
        for s in 0..3000 {
            let v = c.sample(&mut sample_rng(3, s));
            seen[v.text.parse::<usize>().unwrap() - 1] += 1;
        }
        assert!(seen.iter().all(|&k| (850..1150).contains(&k)), "{seen:?}");
    }

    #[test]
    fn numbers_round_trip_through_their_text() {
        for x in [0.0, 1.0, -3.0, 0.1, 1e-7, 123.456, 1e20, 2.5e-300] {
            let t = format_number(x);
            assert_eq!(t.parse::<f64>().unwrap(), x, "{t}");
        }
        assert_eq!(format_number(100.0), "100");
        assert_eq!(format_number(0.1), "0.1");
    }
}
