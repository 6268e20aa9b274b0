//! Kalman filters for one tracked person: a constant-velocity filter on 3D position and an
//! angle-wrapped constant-rate filter on a yaw (torso or gaze). The yaw filter works on the
//! circle: innovations are wrapped to (-180, 180] before the update and the state is wrapped
//! after it, so crossing +-180 degrees never makes a jump.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2, Vector3};

use super::orient::wrap_deg;

type Vector6 = SVector<f64, 6>;
type Matrix6 = SMatrix<f64, 6, 6>;
type Matrix3x6 = SMatrix<f64, 3, 6>;

/// Constant-velocity filter on a 3D position; white-acceleration process noise.
#[derive(Clone, Debug)]
pub struct PositionFilter {
    /// `[x, y, z, vx, vy, vz]`.
    state: Vector6,
    cov: Matrix6,
    /// Acceleration noise spectral density, (m/s^2)^2 per Hz.
    accel_noise: f64,
}

impl PositionFilter {
    /// Starts at `p` with position variance `pos_var` (m^2) and velocity variance `vel_var`.
    pub fn new(p: Vector3<f32>, pos_var: f64, vel_var: f64, accel_noise: f64) -> Self {
        let mut state = Vector6::zeros();
        state.fixed_rows_mut::<3>(0).copy_from(&p.cast::<f64>());
        let mut cov = Matrix6::zeros();
        for i in 0..3 {
            cov[(i, i)] = pos_var;
            cov[(i + 3, i + 3)] = vel_var;
        }
        PositionFilter { state, cov, accel_noise }
    }

    pub fn predict(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let mut f = Matrix6::identity();
        for i in 0..3 {
            f[(i, i + 3)] = dt;
        }
        let q = self.accel_noise;
        let (dt2, dt3) = (dt * dt, dt * dt * dt);
        let mut qm = Matrix6::zeros();
        for i in 0..3 {
            qm[(i, i)] = q * dt3 / 3.0;
            qm[(i, i + 3)] = q * dt2 / 2.0;
            qm[(i + 3, i)] = q * dt2 / 2.0;
            qm[(i + 3, i + 3)] = q * dt;
        }
        self.state = f * self.state;
        self.cov = f * self.cov * f.transpose() + qm;
    }

    fn h() -> Matrix3x6 {
        Matrix3x6::identity()
    }

    /// Innovation covariance for a measurement of variance `r` (m^2 per axis).
    fn innovation_cov(&self, r: f64) -> Matrix3<f64> {
        let h = Self::h();
        h * self.cov * h.transpose() + Matrix3::identity() * r
    }

    /// Squared Mahalanobis distance of a measurement from the prediction.
    pub fn mahalanobis2(&self, z: Vector3<f32>, r: f64) -> f64 {
        let y = z.cast::<f64>() - self.state.fixed_rows::<3>(0);
        match self.innovation_cov(r).try_inverse() {
            Some(inv) => (y.transpose() * inv * y)[(0, 0)],
            None => f64::INFINITY,
        }
    }

    pub fn update(&mut self, z: Vector3<f32>, r: f64) {
        let h = Self::h();
        let s = self.innovation_cov(r);
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.cov * h.transpose() * s_inv;
        let y = z.cast::<f64>() - h * self.state;
        self.state += k * y;
        // Joseph form keeps the covariance symmetric and positive.
        let i_kh = Matrix6::identity() - k * h;
        self.cov = i_kh * self.cov * i_kh.transpose() + k * (Matrix3::identity() * r) * k.transpose();
    }

    pub fn position(&self) -> Vector3<f32> {
        self.state.fixed_rows::<3>(0).into_owned().cast::<f32>()
    }

    pub fn velocity(&self) -> Vector3<f32> {
        self.state.fixed_rows::<3>(3).into_owned().cast::<f32>()
    }

    /// Stops extrapolating: after a long absence the last speed says nothing.
    pub fn damp_velocity(&mut self) {
        for i in 3..6 {
            self.state[i] = 0.0;
        }
    }
}

/// Angle filter `[yaw (deg), yaw rate (deg/s)]` on the circle.
#[derive(Clone, Debug)]
pub struct AngleFilter {
    state: Vector2<f64>,
    cov: Matrix2<f64>,
    /// Angular-acceleration noise spectral density, (deg/s^2)^2 per Hz.
    accel_noise: f64,
}

impl AngleFilter {
    pub fn new(yaw_deg: f32, var_deg2: f64, rate_var: f64, accel_noise: f64) -> Self {
        AngleFilter {
            state: Vector2::new(wrap_deg(yaw_deg) as f64, 0.0),
            cov: Matrix2::new(var_deg2, 0.0, 0.0, rate_var),
            accel_noise,
        }
    }

    pub fn predict(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let f = Matrix2::new(1.0, dt, 0.0, 1.0);
        let q = self.accel_noise;
        let qm = Matrix2::new(q * dt.powi(3) / 3.0, q * dt * dt / 2.0, q * dt * dt / 2.0, q * dt);
        self.state = f * self.state;
        self.state[0] = wrap_deg(self.state[0] as f32) as f64;
        self.cov = f * self.cov * f.transpose() + qm;
    }

    /// The wrapped innovation of a measurement (degrees).
    pub fn innovation(&self, z_deg: f32) -> f64 {
        wrap_deg(z_deg - self.state[0] as f32) as f64
    }

    /// Variance of the innovation for a measurement of variance `r` (deg^2).
    pub fn innovation_var(&self, r: f64) -> f64 {
        self.cov[(0, 0)] + r
    }

    pub fn update(&mut self, z_deg: f32, r: f64) {
        let y = self.innovation(z_deg);
        let s = self.innovation_var(r);
        let k = Vector2::new(self.cov[(0, 0)] / s, self.cov[(1, 0)] / s);
        self.state += k * y;
        self.state[0] = wrap_deg(self.state[0] as f32) as f64;
        let i_kh = Matrix2::new(1.0 - k[0], 0.0, -k[1], 1.0);
        self.cov = i_kh * self.cov * i_kh.transpose() + k * k.transpose() * r;
    }

    /// Yaw in degrees, (-180, 180].
    pub fn yaw_deg(&self) -> f32 {
        wrap_deg(self.state[0] as f32)
    }

    pub fn rate_deg_s(&self) -> f32 {
        self.state[1] as f32
    }

    /// Standard deviation of the yaw estimate, degrees.
    pub fn sigma_deg(&self) -> f32 {
        self.cov[(0, 0)].sqrt() as f32
    }
}

/// The state of `f` relative to `base`, the angle wrapped.
fn offset(f: &AngleFilter, base: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(wrap_deg((f.state[0] - base[0]) as f32) as f64, f.state[1] - base[1])
}

/// The weighted mixture of two filters' Gaussians, as one state and covariance (the angle
/// taken relative to `base`, so that the mixture does not straddle the wrap at +-180).
fn mixture(models: &[AngleFilter; 2], weights: [f64; 2], base: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
    let ds = [offset(&models[0], base), offset(&models[1], base)];
    let mean = ds[0] * weights[0] + ds[1] * weights[1];
    let mut cov = Matrix2::zeros();
    for ((m, d), w) in models.iter().zip(ds).zip(weights) {
        let e = d - mean;
        cov += (m.cov + e * e.transpose()) * w;
    }
    (Vector2::new(wrap_deg((base[0] + mean[0]) as f32) as f64, base[1] + mean[1]), cov)
}

/// A yaw followed by two [`AngleFilter`]s at once, a steady one (little angular acceleration:
/// a head held still, averaged over many frames) and an agile one (a head turning), weighed by
/// how well each has predicted the measurements: the interacting multiple model filter
/// (Blom and Bar-Shalom, 1988). Either model may become the other at `switch_hz`.
#[derive(Clone, Debug)]
pub struct TwoSpeedAngleFilter {
    /// Steady, agile.
    models: [AngleFilter; 2],
    /// Each model's probability.
    prob: [f64; 2],
    switch_hz: f64,
}

impl TwoSpeedAngleFilter {
    /// `accel_noise`: the steady and the agile model's angular-acceleration noise spectral
    /// densities, (deg/s^2)^2 per Hz.
    pub fn new(yaw_deg: f32, var_deg2: f64, rate_var: f64, accel_noise: [f64; 2], switch_hz: f64) -> Self {
        TwoSpeedAngleFilter {
            models: accel_noise.map(|q| AngleFilter::new(yaw_deg, var_deg2, rate_var, q)),
            prob: [0.5, 0.5],
            switch_hz,
        }
    }

    /// The two models mixed into one estimate.
    fn combined(&self) -> (Vector2<f64>, Matrix2<f64>) {
        mixture(&self.models, self.prob, &self.models[1].state)
    }

    /// The probability that the steady model is the right one.
    pub fn steady_probability(&self) -> f64 {
        self.prob[0]
    }

    pub fn predict(&mut self, dt: f64) {
        if dt <= 0.0 {
            return;
        }
        let stay = (-self.switch_hz * dt).exp();
        let from_to = |i: usize, j: usize| if i == j { stay } else { 1.0 - stay };
        let predicted: [f64; 2] = std::array::from_fn(|j| (0..2).map(|i| from_to(i, j) * self.prob[i]).sum());
        let before = self.models.clone();
        for (j, model) in self.models.iter_mut().enumerate() {
            // Each model starts from the mixture of where both were, weighed by how likely
            // each is to have become this one.
            let weights = [0, 1].map(|i| from_to(i, j) * self.prob[i] / predicted[j].max(1e-300));
            (model.state, model.cov) = mixture(&before, weights, &before[j].state);
            model.predict(dt);
        }
        self.prob = predicted;
    }

    /// The wrapped innovation of a measurement against the mixed estimate (degrees).
    pub fn innovation(&self, z_deg: f32) -> f64 {
        wrap_deg(z_deg - self.combined().0[0] as f32) as f64
    }

    /// Variance of that innovation for a measurement of variance `r` (deg^2).
    pub fn innovation_var(&self, r: f64) -> f64 {
        self.combined().1[(0, 0)] + r
    }

    pub fn update(&mut self, z_deg: f32, r: f64) {
        let likelihood = self.models.each_mut().map(|m| {
            let (y, s) = (m.innovation(z_deg), m.innovation_var(r));
            m.update(z_deg, r);
            (-0.5 * y * y / s).exp() / s.sqrt()
        });
        let total = likelihood[0] * self.prob[0] + likelihood[1] * self.prob[1];
        if total > 1e-300 {
            self.prob = [0, 1].map(|j| likelihood[j] * self.prob[j] / total);
        }
    }

    /// Yaw in degrees, (-180, 180].
    pub fn yaw_deg(&self) -> f32 {
        wrap_deg(self.combined().0[0] as f32)
    }

    /// Standard deviation of the yaw estimate, degrees.
    pub fn sigma_deg(&self) -> f32 {
        self.combined().1[(0, 0)].sqrt() as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn position_filter_learns_a_constant_velocity() {
        let mut f = PositionFilter::new(Vector3::new(0.0, 0.0, 1.0), 0.01, 1.0, 0.5);
        for i in 1..=60 {
            f.predict(1.0 / 30.0);
            f.update(Vector3::new(i as f32 * 0.05, 0.0, 1.0), 0.0004);
        }
        assert!((f.velocity().x - 1.5).abs() < 0.05, "{}", f.velocity());
        assert!((f.position().x - 3.0).abs() < 0.02);
        // A far measurement is far in Mahalanobis terms too.
        assert!(f.mahalanobis2(Vector3::new(5.0, 0.0, 1.0), 0.0004) > 100.0);
    }

    /// RMS error against `truth(t)` of a filter fed noisy measurements (sigma 6 degrees) of
    /// it at 30 fps for 2 s, after the first 0.5 s.
    fn rms_following(mut predict_update: impl FnMut(f64, f32) -> f32, truth: impl Fn(f64) -> f32) -> f32 {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        let noise = Normal::new(0.0f32, 6.0).unwrap();
        let mut sq = Vec::new();
        for i in 1..=60 {
            let t = i as f64 / 30.0;
            let yaw = predict_update(1.0 / 30.0, wrap_deg(truth(t) + noise.sample(&mut rng)));
            if t > 0.5 {
                sq.push(wrap_deg(yaw - truth(t)).powi(2));
            }
        }
        (sq.iter().sum::<f32>() / sq.len() as f32).sqrt()
    }

    #[test]
    fn the_two_speed_filter_averages_a_still_head_and_follows_a_turning_one() {
        let (steady, agile) = (5000.0, 160000.0);
        let single = |q: f64| {
            let mut f = AngleFilter::new(170.0, 36.0, 900.0, q);
            move |dt: f64, z: f32| {
                f.predict(dt);
                f.update(z, 36.0);
                f.yaw_deg()
            }
        };
        let two = |probability: std::rc::Rc<std::cell::Cell<f64>>| {
            let mut f = TwoSpeedAngleFilter::new(170.0, 36.0, 900.0, [steady, agile], 1.5);
            move |dt: f64, z: f32| {
                f.predict(dt);
                f.update(z, 36.0);
                probability.set(f.steady_probability());
                f.yaw_deg()
            }
        };
        // A head held still at 170 degrees, near the wrap: nearly as well averaged as by the
        // steady filter alone (3.0 degrees here), better than by the agile one (4.1).
        let still = |_: f64| 170.0f32;
        let p = std::rc::Rc::new(std::cell::Cell::new(0.0));
        let (two_still, agile_still) = (rms_following(two(p.clone()), still), rms_following(single(agile), still));
        assert!(two_still < 0.9 * agile_still, "still: {two_still} against the agile filter's {agile_still}");
        assert!(p.get() > 0.6, "the steady model is the likely one: {}", p.get());
        // A head looking left and right (+-45 degrees, 0.7 Hz) through 180: nearly as well
        // followed as by the agile filter alone (4.4), far better than by the steady one (9.0).
        let turning = |t: f64| wrap_deg(170.0 + 45.0 * (std::f64::consts::TAU * 0.7 * t).sin() as f32);
        let (two_turning, steady_turning) =
            (rms_following(two(p.clone()), turning), rms_following(single(steady), turning));
        assert!(
            two_turning < 0.6 * steady_turning,
            "turning: {two_turning} against the steady filter's {steady_turning}"
        );
        assert!(p.get() < 0.5, "the agile model is the likely one: {}", p.get());
    }

    #[test]
    fn angle_filter_crosses_180_without_a_jump() {
        // Turning at 60 deg/s through 180: 150 -> 210 (= -150).
        let mut f = AngleFilter::new(150.0, 25.0, 100.0, 400.0);
        let mut prev = f.yaw_deg();
        for i in 1..=30 {
            f.predict(1.0 / 30.0);
            f.update(wrap_deg(150.0 + 2.0 * i as f32), 4.0);
            let step = wrap_deg(f.yaw_deg() - prev).abs();
            assert!(step < 5.0, "step {step} at {i}");
            prev = f.yaw_deg();
        }
        assert!((wrap_deg(f.yaw_deg() - (-150.0))).abs() < 3.0, "{}", f.yaw_deg());
        assert!((f.rate_deg_s() - 60.0).abs() < 15.0, "{}", f.rate_deg_s());
    }

    #[test]
    fn a_noisy_measurement_moves_the_estimate_less() {
        let mut trusted = AngleFilter::new(0.0, 100.0, 10.0, 10.0);
        let mut noisy = trusted.clone();
        trusted.update(20.0, 1.0);
        noisy.update(20.0, 900.0);
        assert!(trusted.yaw_deg() > 18.0 && noisy.yaw_deg() < 3.0);
    }
}
