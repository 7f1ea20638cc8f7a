//! `atppnet simulate`: writes a simulated KITTI-format sequence, so the rest of the
//! tool chain (predict, eval, training) can run without a KITTI download.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use crate::formats::SensorPreset;
use crate::sim::{Realism, Scenario, SimConfig};

/// The kind of street to drive through.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ScenarioArg {
    /// Urban street with buildings, parked cars, poles, trees, pedestrians and traffic.
    City,
    /// Divided highway with barriers, guard rails, trucks and roadside trees.
    Highway,
    /// Empty flat ground (calibration).
    Open,
}

impl From<ScenarioArg> for Scenario {
    fn from(s: ScenarioArg) -> Self {
        match s {
            ScenarioArg::City => Scenario::City,
            ScenarioArg::Highway => Scenario::Highway,
            ScenarioArg::Open => Scenario::Open,
        }
    }
}

/// How real the simulation is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RealismArg {
    /// Per-laser calibration, a new azimuth phase every revolution, uneven ground with a
    /// road crown: what an odometry can track.
    Real,
    /// Same column azimuths every scan, beams at bin centres, flat ground (the model the
    /// demo weights were trained on).
    Ideal,
}

impl From<RealismArg> for Realism {
    fn from(r: RealismArg) -> Self {
        match r {
            RealismArg::Real => Realism::Real,
            RealismArg::Ideal => Realism::Ideal,
        }
    }
}

/// Arguments of `atppnet simulate`.
#[derive(Clone, Debug, clap::Args)]
pub struct SimulateArgs {
    /// Sequence directory to create (KITTI layout: velodyne/*.bin, poses.txt, times.txt,
    /// calib.txt, sim.json). It must not exist or be empty, unless --force. A path
    /// ending in `.mcap` writes a ROS 2 MCAP log instead: PointCloud2 (x, y, z,
    /// intensity) on /velodyne_points in frame `velodyne`, 10 Hz stamps.
    #[arg(long)]
    pub out: PathBuf,
    /// Seed of the road, the street, the traffic and the sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Number of scans to write.
    #[arg(long, default_value_t = 150)]
    pub frames: usize,
    /// Kind of street.
    #[arg(long, value_enum, default_value_t = ScenarioArg::City)]
    pub scenario: ScenarioArg,
    /// Sensor model.
    #[arg(long, value_enum, default_value_t = SensorPreset::Kitti)]
    pub sensor: SensorPreset,
    /// Sensor calibration and ground: `real` or `ideal`.
    #[arg(long, value_enum, default_value_t = RealismArg::Real)]
    pub realism: RealismArg,
    /// Threads per scan (0: all cores). The output does not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Replace the output directory if it already holds files.
    #[arg(long)]
    pub force: bool,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

impl SimulateArgs {
    /// The simulator configuration these arguments describe.
    pub fn config(&self) -> SimConfig {
        SimConfig {
            seed: self.seed,
            frames: self.frames,
            scenario: self.scenario.into(),
            sensor: self.sensor.sim_model(),
            threads: self.threads,
            realism: self.realism.into(),
        }
    }
}

/// Runs `atppnet simulate`: simulates and writes the sequence, reporting progress on
/// stderr and a one-line summary on stdout.
pub fn run_simulate(args: &SimulateArgs) -> crate::Result<()> {
    let cfg = args.config();
    let start = Instant::now();
    // Progress is a single rewritten line, which only makes sense on a terminal.
    let live = !args.quiet && std::io::stderr().is_terminal();
    let mut last_pct = usize::MAX;
    let progress = |done: usize, total: usize| {
        let pct = done * 100 / total.max(1);
        if live && (pct != last_pct || done == total) {
            last_pct = pct;
            eprint!("\rsimulating {done}/{total} scans");
            if done == total {
                eprintln!();
            }
        }
    };
    let points = crate::robotlog::write_simulation(&args.out, &cfg, args.force, progress)?;
    if !args.quiet {
        let n = points.len().max(1);
        let mean = points.iter().sum::<usize>() / n;
        println!(
            "wrote {} scans ({} scenario, seed {}, {} points per scan on average) to {} in {:.1} s",
            points.len(),
            cfg.scenario,
            cfg.seed,
            mean,
            args.out.display(),
            start.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
