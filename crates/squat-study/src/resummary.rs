//! Reading a study's CSV back (`squat sweep … --from all.csv`): the rows of merged shards
//! become [`Outcome`]s again, so the JSON summary, the figure and the benchmark table of a
//! study flown in shards are made exactly as if it had been flown in one run.
//!
//! The CSV must be the one these flags write: the same header (with or without the timing
//! columns of `--timings`), each row's grid values those of its grid point, and the flights
//! in increasing order, each at most once (the shards concatenated in order under one
//! header). Anything else is refused with the file and line.

use std::path::Path;

use super::limits::{MAX_FLIGHTS, MAX_STUDY_CSV_BYTES};
use super::sweep::{Outcome, StudyPlan, StudyScenario, summary_columns};

/// The rows of a study CSV, checked against `plan`.
#[derive(Clone, Debug)]
pub struct ReadBack {
    /// The flights, in flight order.
    pub outcomes: Vec<Outcome>,
    /// The summary columns the file has.
    pub columns: Vec<String>,
    /// Whether it has the timing columns (`--timings`).
    pub timings: bool,
}

/// Split CSV text into records of cells (RFC 4180 quoting: a quoted cell may hold commas,
/// doubled quotes and line breaks), each with the line it starts on (1-based).
pub fn csv_records(text: &str) -> Result<Vec<(usize, Vec<String>)>, String> {
    csv_records_at_most(text, usize::MAX)
}

/// [`csv_records`], refused once there are more than `max` records (before they are all
/// held: memory stays within `max` records and the text).
pub fn csv_records_at_most(text: &str, max: usize) -> Result<Vec<(usize, Vec<String>)>, String> {
    let mut records = Vec::new();
    for_each_csv_record(
        text,
        max,
        |e| e,
        |start, cells| {
            records.push((start, cells.to_vec()));
            Ok(())
        },
    )?;
    Ok(records)
}

/// Visit the records of CSV text one at a time, as [`csv_records`] splits them, with the
/// line each starts on: only one record's cells are held at a time, so reading a file
/// costs its text and what `visit` keeps. Refused once there are more than `max` records;
/// a syntax error becomes an `E` through `syntax`, and `visit`'s first error stops it.
pub fn for_each_csv_record<E>(
    text: &str,
    max: usize,
    syntax: impl Fn(String) -> E,
    mut visit: impl FnMut(usize, &[String]) -> Result<(), E>,
) -> Result<(), E> {
    let mut count = 0usize;
    let mut cells: Vec<String> = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut line = 1;
    let mut start = 1;
    let mut emit = |start: usize, cells: &mut Vec<String>| -> Result<(), E> {
        count += 1;
        if count > max {
            return Err(syntax(format!(
                "line {start}: more than {max} records (a header and at most {} flights)",
                max.saturating_sub(1)
            )));
        }
        visit(start, cells)?;
        cells.clear();
        Ok(())
    };
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '"' if quoted && chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            '"' if quoted => quoted = false,
            '"' if cur.is_empty() => quoted = true,
            '"' => {
                return Err(syntax(format!(
                    "line {line}: a quote inside an unquoted cell"
                )));
            }
            '\n' if !quoted => {
                line += 1;
                if cur.ends_with('\r') {
                    cur.pop();
                }
                cells.push(std::mem::take(&mut cur));
                emit(start, &mut cells)?;
                start = line;
            }
            ',' if !quoted => cells.push(std::mem::take(&mut cur)),
            c => {
                if c == '\n' {
                    line += 1;
                }
                cur.push(c);
            }
        }
    }
    if quoted {
        return Err(syntax(format!("line {start}: a quoted cell is not closed")));
    }
    if !cur.is_empty() || !cells.is_empty() {
        cells.push(cur);
        emit(start, &mut cells)?;
    }
    Ok(())
}

/// A summary cell as the JSON value it was written from: empty is null, `true`/`false`
/// booleans, whole numbers integers, other numbers floats (parsed exactly), the rest text.
pub fn cell_value(cell: &str) -> serde_json::Value {
    use serde_json::Value;
    match cell {
        "" => Value::Null,
        "true" => Value::Bool(true),
        "false" => Value::Bool(false),
        _ => {
            let float = cell.contains(['.', 'e', 'E']);
            if !float {
                if let Ok(u) = cell.parse::<u64>() {
                    return u.into();
                }
                if let Ok(i) = cell.parse::<i64>() {
                    return i.into();
                }
            }
            match cell.parse::<f64>() {
                Ok(x)
                    if x.is_finite()
                        && cell.starts_with(|c: char| c.is_ascii_digit() || c == '-') =>
                {
                    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
                }
                _ => Value::String(cell.to_string()),
            }
        }
    }
}

/// Read `path` (named by `flag` in errors) as the CSV of `plan` on `study`.
pub fn read_study_csv(
    flag: &str,
    path: &Path,
    study: &StudyScenario,
    plan: &StudyPlan,
) -> Result<ReadBack, String> {
    let text = squat_core::util::read_input_to_string(path, MAX_STUDY_CSV_BYTES)
        .map_err(|e| format!("{flag} {e}"))?;
    parse_study_csv(flag, &path.display().to_string(), &text, study, plan)
}

/// The summary columns and whether the timing columns are there, from a study CSV's
/// header, or why the header is not one these flags write.
fn study_header(
    flag: &str,
    name: &str,
    header: &[String],
    study: &StudyScenario,
    plan: &StudyPlan,
) -> Result<(Vec<String>, bool), String> {
    let own = plan.columns();
    let mut found = None;
    for timings in [false, true] {
        let columns = summary_columns(study, timings)?;
        let mut expected = own.clone();
        expected.extend(columns.iter().cloned());
        expected.push("error".into());
        if header == expected.as_slice() {
            found = Some((columns, timings));
            break;
        }
        if !timings {
            // Keep the first difference against the plain header for the message.
            if let Some(i) =
                (0..expected.len().max(header.len())).find(|&i| header.get(i) != expected.get(i))
                && i < own.len()
            {
                return Err(format!(
                    "{flag} {name}: line 1: column {} is `{}`, these flags give `{}` (re-summarise with the --grid/--vary flags the sweep was flown with)",
                    i + 1,
                    header.get(i).map_or("(none)", String::as_str),
                    expected.get(i).map_or("(none)", String::as_str)
                ));
            }
        }
    }
    let Some((columns, timings)) = found else {
        return Err(format!(
            "{flag} {name}: line 1: the summary columns are not those of this scenario's sweep CSV (same scenario and flags, with or without --timings)"
        ));
    };
    Ok((columns, timings))
}

/// [`read_study_csv`] of text already read, named `name` in errors (each error starts
/// with `FLAG NAME: `, and with the line when it is about one).
pub fn parse_study_csv(
    flag: &str,
    name: &str,
    text: &str,
    study: &StudyScenario,
    plan: &StudyPlan,
) -> Result<ReadBack, String> {
    // Rows are turned into outcomes one at a time as the text is split, and at most a
    // header and MAX_FLIGHTS rows are read: memory is the text and the outcomes (a file of
    // newlines used to take about 45 times its size before the row count was checked).
    let own = plan.columns();
    let samples = plan.samples.max(1);
    let first_summary = own.len();
    let numeric = crate::sweep::numeric_summary_fields(study);
    // The scenario every flown row names, unless a grid or a draw sets the name itself.
    let fixed_name = (!plan.grids.iter().any(|g| g.key == "name")
        && !plan.varies.iter().any(|v| v.key == "name"))
    .then(|| study.base.name.clone());
    let mut found: Option<(Vec<String>, Vec<String>, bool)> = None;
    let mut outcomes: Vec<Outcome> = Vec::new();
    for_each_csv_record(
        text,
        MAX_FLIGHTS + 1,
        |e| format!("{flag} {name}: {e}"),
        |line, row| {
            let Some((header, columns, _)) = &found else {
                let (columns, timings) = study_header(flag, name, row, study, plan)?;
                found = Some((row.to_vec(), columns, timings));
                return Ok(());
            };
            let at = |what: String| format!("{flag} {name}: line {line}: {what}");
            if row.first().is_some_and(|c| c == "flight") {
                return Err(at(
                    "a second header: join the shards with `awk 'FNR > 1 || NR == 1' part-*.csv`"
                        .into(),
                ));
            }
            if row.len() != header.len() {
                return Err(at(format!(
                    "{} cells, the header has {}",
                    row.len(),
                    header.len()
                )));
            }
            let index = |i: usize| {
                row[i]
                    .parse::<usize>()
                    .map_err(|_| at(format!("`{}` is not a {}", row[i], own[i])))
            };
            let (flight, point, sample) = (index(0)?, index(1)?, index(2)?);
            if point >= plan.points() || sample >= samples || flight != point * samples + sample {
                return Err(at(format!(
                    "flight {flight} (grid point {point}, sample {sample}) is not a flight of these flags ({} grid points × {samples} samples)",
                    plan.points()
                )));
            }
            for (k, (g, v)) in plan.grids.iter().zip(plan.point_values(point)).enumerate() {
                if row[3 + k] != v.text {
                    return Err(at(format!(
                        "grid point {point} has {}={}, these flags give {}",
                        g.key,
                        row[3 + k],
                        v.text
                    )));
                }
            }
            if let Some(prev) = outcomes.last()
                && prev.flight >= flight
            {
                return Err(at(format!(
                    "flight {flight} after flight {}: concatenate the shards in order, each once",
                    prev.flight
                )));
            }
            // A summary value that is not a finite number where the sweep writes numbers
            // (`inf`, `NaN`, text) would be read as a missing metric and pass as a success.
            for (k, (c, v)) in columns
                .iter()
                .zip(&row[first_summary..row.len() - 1])
                .enumerate()
            {
                let number = v.is_empty()
                    || v == "true"
                    || v == "false"
                    || v.parse::<f64>().is_ok_and(f64::is_finite);
                if numeric.contains(c) && !number {
                    return Err(at(format!(
                        "column {} (`{c}`): `{v}` is not a finite number",
                        first_summary + k + 1
                    )));
                }
            }
            let error = &row[row.len() - 1];
            // A flown row names the scenario it flew: another scenario's study with the
            // same grids would otherwise be summarised under this one's name.
            if let (true, Some(k), Some(own_name)) = (
                error.is_empty(),
                columns.iter().position(|c| c == "scenario"),
                fixed_name.as_deref(),
            ) && row[first_summary + k] != own_name
            {
                return Err(at(format!(
                    "column {} (`scenario`): `{}` is not this study's scenario `{own_name}`",
                    first_summary + k + 1,
                    row[first_summary + k]
                )));
            }
            let (fields, error) = if error.is_empty() {
                let fields = columns
                    .iter()
                    .zip(&row[first_summary..row.len() - 1])
                    .map(|(c, v)| (c.clone(), cell_value(v)))
                    .collect();
                (fields, None)
            } else {
                (Vec::new(), Some(error.clone()))
            };
            outcomes.push(Outcome {
                flight,
                point,
                fields,
                error,
            });
            Ok(())
        },
    )?;
    let Some((_, columns, timings)) = found else {
        return Err(format!("{flag} {name}: empty file (no header)"));
    };
    Ok(ReadBack {
        outcomes,
        columns,
        timings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_keep_quoted_commas_quotes_and_line_breaks() {
        let r = csv_records("a,b,c\n1,\"x, \"\"y\"\"\nz\",\r\n2,,3").unwrap();
        assert_eq!(r.len(), 3);
        assert_eq!(r[1], (2, vec!["1".into(), "x, \"y\"\nz".into(), "".into()]));
        assert_eq!(r[2], (4, vec!["2".into(), "".into(), "3".into()]));
        assert!(csv_records("a,\"b\n").is_err());
        assert!(csv_records("a,b\"c\n").is_err());
    }

    #[test]
    fn records_are_visited_one_at_a_time_and_refused_past_the_limit() {
        let mut seen = Vec::new();
        let r = for_each_csv_record(
            "h\n1\n2\n3\n",
            3,
            |e| e,
            |line, cells| {
                seen.push((line, cells.to_vec()));
                Ok(())
            },
        );
        let err = r.unwrap_err();
        assert!(err.starts_with("line 4: more than 3 records"), "{err}");
        assert_eq!(
            seen.len(),
            3,
            "the fourth record is refused before it is visited"
        );
        let r = for_each_csv_record(
            "a\nb\nc\n",
            9,
            |e| e,
            |line, _| {
                if line == 2 {
                    Err("stop".to_string())
                } else {
                    Ok(())
                }
            },
        );
        assert_eq!(r, Err("stop".to_string()));
    }

    #[test]
    fn cells_come_back_as_the_values_written() {
        use serde_json::json;
        for v in [
            json!(0.1),
            json!(1.0),
            json!(-2.5e-7),
            json!(300),
            json!(true),
            json!(false),
        ] {
            assert_eq!(cell_value(&v.to_string()), v, "{v}");
        }
        assert_eq!(cell_value(""), serde_json::Value::Null);
        assert_eq!(cell_value("GoalReached"), json!("GoalReached"));
        assert_eq!(cell_value("inf"), json!("inf"));
        let x = 0.123_456_789_012_345_68_f64;
        assert_eq!(cell_value(&json!(x).to_string()).as_f64(), Some(x));
    }
}
