//! Named gain presets: seed 001's four gain sets and the stable defaults, as `--set` lines.
//!
//! On the coupled rigid-body dynamics seed 001's sets are a lesson, not a default: with
//! λ = K = 0 nothing corrects the attitude, and (100, 10, 20, 20) diverges because its
//! attitude loop (poles near −λ/2 and −K) is no faster than its position loop (√Kp).

/// A named list of overrides.
#[derive(Clone, Copy, Debug)]
pub struct Preset {
    /// Name used by `--preset`.
    pub name: &'static str,
    /// What it shows.
    pub description: &'static str,
    /// The overrides it applies.
    pub sets: &'static [&'static str],
}

/// Every preset.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "seed001-p",
        description: "seed 001 (Kp, Kd, λ, K) = (100, 0, 0, 0): no damping, no attitude correction",
        sets: &[
            "controller.kind=sliding",
            "controller.kp=100",
            "controller.kd=0",
            "controller.lambda=0",
            "controller.k=0",
        ],
    },
    Preset {
        name: "seed001-pd",
        description: "seed 001 (100, 10, 0, 0): damped position loop, no attitude correction",
        sets: &[
            "controller.kind=sliding",
            "controller.kp=100",
            "controller.kd=10",
            "controller.lambda=0",
            "controller.k=0",
        ],
    },
    Preset {
        name: "seed001-lambda5",
        description: "seed 001 (100, 10, 5, 0): sliding surface without reaching gain",
        sets: &[
            "controller.kind=sliding",
            "controller.kp=100",
            "controller.kd=10",
            "controller.lambda=5",
            "controller.k=0",
        ],
    },
    Preset {
        name: "seed001-sliding",
        description: "seed 001 (100, 10, 20, 20): attitude loop no faster than the position loop; diverges on the coupled vehicle",
        sets: &[
            "controller.kind=sliding",
            "controller.kp=100",
            "controller.kd=10",
            "controller.lambda=20",
            "controller.k=20",
        ],
    },
    Preset {
        name: "stable",
        description: "(100, 20, 80, 80): attitude loop 4× faster than the position loop (the warehouse default)",
        sets: &[
            "controller.kind=sliding",
            "controller.kp=100",
            "controller.kd=20",
            "controller.lambda=80",
            "controller.k=80",
        ],
    },
    Preset {
        name: "gentle",
        description: "(16, 8, 20, 20): slow position loop under seed 001's attitude gains; stable",
        sets: &[
            "controller.kind=sliding",
            "controller.kp=16",
            "controller.kd=8",
            "controller.lambda=20",
            "controller.k=20",
        ],
    },
];

/// Look a preset up by name.
pub fn preset(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}

/// What `--preset NAME --set …` means: the preset's overrides (if a name is given) followed
/// by `sets`, in order. An unknown name is an error that lists the known ones.
pub fn overrides_with_preset(name: Option<&str>, sets: &[String]) -> Result<Vec<String>, String> {
    let mut all = Vec::new();
    if let Some(name) = name {
        let p = preset(name).ok_or_else(|| {
            let names: Vec<_> = PRESETS.iter().map(|p| p.name).collect();
            format!(
                "--preset {name}: no such preset (known: {})",
                names.join(", ")
            )
        })?;
        all.extend(p.sets.iter().map(|s| s.to_string()));
    }
    all.extend(sets.iter().cloned());
    Ok(all)
}
