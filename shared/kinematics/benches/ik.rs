//! `cargo bench -p copycell-kinematics --bench ik`: closed-form IK per pose, p50 and p99 over
//! 100 000 random reachable poses (target ≤ 2 µs), with DH forward kinematics timed in the
//! same run as the yardstick (IK checks each of its up-to-eight answers with one FK each).

use std::hint::black_box;
use std::time::Instant;

use copycell_kinematics::{Arm, Joints, inverse};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    const N: usize = 100_000;
    let mut rng = SmallRng::seed_from_u64(3);
    println!("| arm | FK p50 (ns) | IK p50 (ns) | IK p99 (ns) | IK ÷ FK (p50) | solutions per pose |");
    println!("|---|---|---|---|---|---|");
    for (name, arm) in [("UR5", Arm::UR5), ("UR5e", Arm::UR5E)] {
        let configs: Vec<Joints> = (0..N).map(|_| Joints::from_fn(|_, _| rng.random_range(-3.1..3.1))).collect();
        let poses: Vec<_> = configs.iter().map(|q| arm.forward(q)).collect();
        let (mut fk, mut ik) = (Vec::with_capacity(N), Vec::with_capacity(N));
        let mut found = 0usize;
        for (q, pose) in configs.iter().zip(&poses) {
            let t0 = Instant::now();
            black_box(arm.forward(black_box(q)));
            let t1 = Instant::now();
            let s = inverse(&arm, black_box(pose));
            let t2 = Instant::now();
            found += black_box(s).len();
            fk.push((t1 - t0).as_secs_f64() * 1e9);
            ik.push((t2 - t1).as_secs_f64() * 1e9);
        }
        fk.sort_by(f64::total_cmp);
        ik.sort_by(f64::total_cmp);
        let (f50, i50, i99) = (percentile(&fk, 0.5), percentile(&ik, 0.5), percentile(&ik, 0.99));
        println!("| {name} | {f50:.0} | {i50:.0} | {i99:.0} | {:.1}× | {:.2} |", i50 / f50, found as f64 / N as f64);
    }
}
