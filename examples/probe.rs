use dgrasp::sim::hand_model::HandModel;
use dgrasp::sim::scenarios::*;
use dgrasp::sim::world::*;
use std::time::Instant;
fn main() {
    let model = HandModel::builtin_mano();
    let mut w = HandWorld::new(&model, SimConfig { solver_iterations: 1, ..SimConfig::default() });
    for mass in [0.3, 0.9] {
        reset_palm_hold(&mut w, mass).unwrap();
        let z0 = w.object_state().unwrap().position[2];
        let t0 = Instant::now();
        let mut tg = palm_hold_targets(&model, 0.7);
        w.set_gains(PdGains { kp_translation: 500.0, ..PdGains::REFERENCE });
        let up = palm_up_base().rotation.inverse_transform_vector(&nalgebra::Vector3::new(0.0, 0.0, 10.0 * mass));
        let mut ff = vec![0.0; 51]; ff[0] = up.x; ff[1] = up.y; ff[2] = up.z; w.set_feedforward(&ff).unwrap();
        w.set_targets(&tg).unwrap();
        for s in 0..150 {
            if (20..50).contains(&s) { tg[1] = -0.1 * (s - 19) as f64 / 30.0; w.set_targets(&tg).unwrap(); }
            w.step_control().unwrap();
            if s % 25 == 0 || s == 149 { let o = w.object_state().unwrap(); let c = w.contacts(); println!("m={mass} s={s} obj z {:.4} (dz {:.4}) x {:.4} touching {} wrist q {:.4?}", o.position[2], o.position[2]-z0, o.position[0], c.touching.iter().filter(|t| **t).count(), &w.q()[..3]); }
        }
        println!("{:.1} cps", 150.0 / t0.elapsed().as_secs_f64());
    }
}
