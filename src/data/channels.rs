//! The rig-log channels (docs/rig.md §7): names, units, meaning.

/// Number of channels after `t_s`.
pub const N: usize = 11;

/// One channel of a rig log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    /// Column name.
    pub name: &'static str,
    /// Unit as written in the units line.
    pub unit: &'static str,
    /// Meaning.
    pub description: &'static str,
    /// Decimals written in CSV (the logger's resolution).
    pub decimals: usize,
}

/// Time column.
pub const TIME: Channel = Channel {
    name: "t_s",
    unit: "s",
    description: "time since the logger started",
    decimals: 4,
};

/// The channels after `t_s`, in the logger's column order.
pub const CHANNELS: [Channel; N] = [
    Channel {
        name: "heave_cmd_m",
        unit: "m",
        description: "Stewart platform heave command",
        decimals: 5,
    },
    Channel {
        name: "mru_heave_m",
        unit: "m",
        description: "MRU heave estimate",
        decimals: 5,
    },
    Channel {
        name: "mru_vel_mps",
        unit: "m/s",
        description: "MRU heave velocity",
        decimals: 5,
    },
    Channel {
        name: "gt001_stroke_m",
        unit: "m",
        description: "main cylinder stroke from the wire encoder",
        decimals: 5,
    },
    Channel {
        name: "pt001_air_bar",
        unit: "bar",
        description: "air pressure at the accumulator top (gauge)",
        decimals: 4,
    },
    Channel {
        name: "pt002_fluid_bar",
        unit: "bar",
        description: "fluid pressure at the cylinders (gauge)",
        decimals: 4,
    },
    Channel {
        name: "wt001_rack_N",
        unit: "N",
        description: "force of the rack on the crown block (up +)",
        decimals: 1,
    },
    Channel {
        name: "wt002_hook_N",
        unit: "N",
        description: "hookload (tension +)",
        decimals: 1,
    },
    Channel {
        name: "wt003_wob_N",
        unit: "N",
        description: "force at the floor",
        decimals: 1,
    },
    Channel {
        name: "drive_speed_rpm",
        unit: "rpm",
        description: "motor speed (stroke extending +)",
        decimals: 1,
    },
    Channel {
        name: "drive_torque_sp_Nm",
        unit: "Nm",
        description: "motor torque setpoint from the PLC",
        decimals: 4,
    },
];

/// Index of each channel in [`CHANNELS`] (and in `Sample::v`).
pub mod ix {
    /// heave_cmd_m
    pub const HEAVE: usize = 0;
    /// mru_heave_m
    pub const MRU_HEAVE: usize = 1;
    /// mru_vel_mps
    pub const MRU_VEL: usize = 2;
    /// gt001_stroke_m
    pub const STROKE: usize = 3;
    /// pt001_air_bar
    pub const P_AIR: usize = 4;
    /// pt002_fluid_bar
    pub const P_FLUID: usize = 5;
    /// wt001_rack_N
    pub const RACK: usize = 6;
    /// wt002_hook_N
    pub const HOOK: usize = 7;
    /// wt003_wob_N
    pub const WOB: usize = 8;
    /// drive_speed_rpm
    pub const SPEED: usize = 9;
    /// drive_torque_sp_Nm
    pub const TORQUE_SP: usize = 10;
}

/// Model outputs compared with measurements (docs/rig.md §7: the outputs to compare), in the
/// order every per-output array follows (`identify::replay::OUT_CHANNELS`).
pub const OUTPUTS: [usize; 5] = [ix::HOOK, ix::P_AIR, ix::P_FLUID, ix::STROKE, ix::WOB];

/// How many outputs are compared ([`OUTPUTS`]): the length of every per-output array.
pub const N_OUT: usize = OUTPUTS.len();

/// Index of a channel by name.
pub fn index_of(name: &str) -> Option<usize> {
    CHANNELS.iter().position(|c| c.name == name)
}

/// One logged sample: time and the channels in [`CHANNELS`] order (units of the log).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time, s.
    pub t_s: f64,
    /// Values.
    pub v: [f64; N],
}
