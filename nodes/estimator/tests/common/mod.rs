//! What the estimator tests share: the truth simulator's frame as the estimator takes it.
use ascent_estimator::Measurement;
use ascent_plant::Plant;

pub fn meas(p: &mut Plant) -> Measurement {
    let s = p.sensors();
    Measurement {
        altitude_m: s.altitude_m,
        velocity_mps: s.velocity_mps,
        mass_kg: s.mass_kg,
        range_m: s.range_m,
        overload_x: s.overload_x,
        overload_y: s.overload_y,
    }
}
