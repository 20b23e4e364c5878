//! `uncertainty.png`: the measures of one mapping run against the distance
//! travelled, stacked as in Fig. 8 (e)–(h) of Blanco et al. (2008) — EMMI, the
//! joint path–map entropy, N_eff and the particle area — with the resamplings
//! faint behind them, where each loop-closure detector fired, and, when the truth
//! is known (a simulated run), where the robot really closed the loop.
//!
//! `emslam map` and `emslam demo` both draw it from a [`Trace`].

use std::io;

use emslam_io::plot::{Marker, MarkerStyle, Panel, Rgb, Series, Stroke, line_charts};
use emslam_slam::detect::ClosureFlags;
use emslam_slam::uncertainty::StepMeasures;

/// The per-update measures of one run, as drawn.
#[derive(Clone, Debug, Default)]
pub struct Trace {
    /// Distance travelled at each measured update, metres.
    pub distance_m: Vec<f64>,
    /// EMMI, bits per cell.
    pub emmi: Vec<f64>,
    /// Joint path–map entropy, nats.
    pub joint_entropy_nats: Vec<f64>,
    /// Effective sample size after resampling.
    pub n_eff: Vec<f64>,
    /// Particle area, m².
    pub particle_area_m2: Vec<f64>,
    /// The particle count (the ceiling of N_eff).
    pub particles: usize,
    /// Distances at which the filter resampled, metres.
    pub resampled_at_m: Vec<f64>,
    /// Distances at which the EMMI detector fired, metres.
    pub emmi_detections_m: Vec<f64>,
    /// Distances at which the N_eff detector fired, metres.
    pub n_eff_detections_m: Vec<f64>,
    /// Distances at which the particle-area detector fired, metres.
    pub particle_area_detections_m: Vec<f64>,
    /// Distances of the true loop closures, metres (empty when not known).
    pub true_closures_m: Vec<f64>,
}

impl Trace {
    /// An empty trace of a filter with `particles` particles and the true loop
    /// closures at `true_closures_m` (empty when not known).
    pub fn new(particles: usize, true_closures_m: Vec<f64>) -> Trace {
        Trace {
            particles,
            true_closures_m,
            ..Trace::default()
        }
    }

    /// Adds a resampling at `distance_m` (whether or not it was measured).
    pub fn resampled_at(&mut self, distance_m: f64) {
        self.resampled_at_m.push(distance_m);
    }

    /// Adds one measured update at `distance_m` and what the detectors said of it.
    pub fn push(&mut self, distance_m: f64, m: &StepMeasures, fired: &ClosureFlags) {
        self.distance_m.push(distance_m);
        self.emmi.push(m.emmi);
        self.joint_entropy_nats.push(m.joint_entropy_nats);
        self.n_eff.push(m.n_eff);
        self.particle_area_m2.push(m.particle_area_m2);
        for (on, list) in [
            (fired.emmi, &mut self.emmi_detections_m),
            (fired.n_eff, &mut self.n_eff_detections_m),
            (fired.particle_area, &mut self.particle_area_detections_m),
        ] {
            if on {
                list.push(distance_m);
            }
        }
    }
}

/// Image size of [`render`], pixels.
pub const SIZE: (u32, u32) = (1200, 1400);

fn markers(at: &[f64], color: usize, label: &str, style: MarkerStyle) -> Vec<Marker> {
    at.iter()
        .map(|&x| Marker {
            x,
            color,
            label: label.into(),
            style,
        })
        .collect()
}

/// The four panels.
pub fn panels(trace: &Trace) -> Vec<Panel> {
    let line = |label: &str, values: &[f64]| Series {
        label: label.into(),
        points: trace
            .distance_m
            .iter()
            .copied()
            .zip(values.iter().copied())
            .collect(),
        color: 0,
        stroke: Stroke::Thin,
    };
    let common = |detections: &[f64], detector: &str| {
        let mut m = markers(&trace.resampled_at_m, 1, "resampling", MarkerStyle::Faint);
        m.extend(markers(
            detections,
            2,
            &format!("loop closure detected ({detector})"),
            MarkerStyle::Solid,
        ));
        m.extend(markers(
            &trace.true_closures_m,
            6,
            "true loop closure",
            MarkerStyle::Dashed,
        ));
        m
    };
    let x_label = "distance travelled (m)".to_string();
    vec![
        Panel {
            title: "EMMI: mean information of the expected map".into(),
            x_label: x_label.clone(),
            y_label: "EMMI (bits/cell)".into(),
            series: vec![line("EMMI", &trace.emmi)],
            markers: common(&trace.emmi_detections_m, "EMMI rise"),
            legend_outside: true,
            ..Panel::default()
        },
        Panel {
            title: "Joint path–map entropy, eq. (11)".into(),
            x_label: x_label.clone(),
            y_label: "joint entropy (nats)".into(),
            series: vec![line("joint entropy", &trace.joint_entropy_nats)],
            markers: common(&[], ""),
            legend_outside: true,
            ..Panel::default()
        },
        Panel {
            title: format!(
                "Effective sample size N_eff after resampling, of {} particles",
                trace.particles
            ),
            x_label: x_label.clone(),
            y_label: "N_eff (particles)".into(),
            series: vec![line("N_eff", &trace.n_eff)],
            markers: common(&trace.n_eff_detections_m, "N_eff fall"),
            legend_outside: true,
            ..Panel::default()
        },
        Panel {
            title: "Particle area: 99.7 % ellipse of the particles' x–y".into(),
            x_label,
            y_label: "particle area (m²)".into(),
            series: vec![line("particle area", &trace.particle_area_m2)],
            markers: common(&trace.particle_area_detections_m, "particle-area fall"),
            legend_outside: true,
            ..Panel::default()
        },
    ]
}

/// Draws the four panels stacked, [`SIZE`] pixels.
///
/// # Errors
/// If drawing fails.
pub fn render(trace: &Trace) -> io::Result<Rgb> {
    line_charts(&panels(trace), 1, (SIZE.0, SIZE.1 / 4))
}
