//! Runs one scenario 20 times, for profiling:
//! `cargo run --release -p bimanual-sim --example profile_run -- velocity`

use bimanual_kinematics::control::Level;
use bimanual_sim::{KinematicEngine, RunOptions, Runner, Scenario, Setup};

fn main() {
    let level = std::env::args()
        .nth(1)
        .and_then(|s| Level::parse(&s))
        .unwrap_or(Level::Position);
    let robot = bimanual_humanoid::robot().unwrap();
    let scenario = Scenario::load("paper-rmrc").unwrap();
    let t = std::time::Instant::now();
    for _ in 0..20 {
        let s = Setup::new(&robot, &scenario, &RunOptions::new(level)).unwrap();
        let engine = Box::new(KinematicEngine::new(s.q0));
        let mut r = Runner::new(s, engine).unwrap();
        r.advance(usize::MAX).unwrap();
        std::hint::black_box(r.into_record().len());
    }
    println!("{:.2} ms per run", t.elapsed().as_secs_f64() * 1e3 / 20.0);
}
