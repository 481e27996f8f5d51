//! Reading an amplitude at the drive frequency from a sampled signal.

use crate::error::Error;
use crate::scene::Estimator;
use rustfft::num_complex::Complex;
use rustfft::FftPlanner;
use std::cell::RefCell;

thread_local! {
    static PLANNER: RefCell<FftPlanner<f64>> = RefCell::new(FftPlanner::new());
}

/// The discrete Fourier transform of `s` (forward, unnormalised).
fn transform(s: &[f64]) -> Vec<Complex<f64>> {
    let mut buf: Vec<Complex<f64>> = s.iter().map(|&v| Complex::new(v, 0.0)).collect();
    if !s.is_empty() {
        let fft = PLANNER.with(|p| p.borrow_mut().plan_fft_forward(s.len()));
        fft.process(&mut buf);
    }
    buf
}

/// The magnitude `|X_k|/M` of a bin of an M-sample transform.
fn bin_magnitude(c: Complex<f64>, m: usize) -> f64 {
    c.norm() * (1.0 / m as f64)
}

/// The angular frequency `2 pi k / (M dt)` of bin k of an M-sample transform.
fn bin_frequency(k: usize, m: usize, dt: f64) -> f64 {
    2.0 * std::f64::consts::PI * k as f64 / (m as f64 * dt)
}

/// The one-sided magnitude spectrum `|rfft(s)|/M` of `s` (length M), with the
/// angular frequency of each bin `w_k = 2 pi k / (M dt)`, k = 0..=M/2.
pub fn spectrum(s: &[f64], dt: f64) -> (Vec<f64>, Vec<f64>) {
    let m = s.len();
    let buf = transform(s);
    let half = m / 2;
    let freqs = (0..=half).map(|k| bin_frequency(k, m, dt)).collect();
    let mags = buf[..=half.min(m.saturating_sub(1))].iter().map(|&c| bin_magnitude(c, m)).collect();
    (freqs, mags)
}

/// The paper's estimator (`docs/model.md` §6): the spectrum of the last
/// `window` fraction of the samples, the first bin above `omega` (k = 0
/// excluded), and linear interpolation of the magnitude between it and the
/// bin below, at `omega`. Only those two bins' magnitudes are taken, as
/// [`spectrum`] gives them.
pub fn paper_amplitude(s: &[f64], dt: f64, omega: f64, window: f64) -> Result<f64, Error> {
    let m = (s.len() as f64 * window) as usize;
    let tail = &s[s.len() - m..];
    let half = m / 2;
    let w = |k: usize| bin_frequency(k, m, dt);
    let k = (1..=half).find(|&k| w(k) > omega).ok_or_else(|| {
        Error::Invalid(format!(
            "the drive frequency {} is above the highest frequency {:.4} the paper estimator's window resolves",
            crate::io::number(omega),
            w(half)
        ))
    })?;
    if k < 2 {
        return Err(Error::Invalid(format!(
            "the paper estimator's window ({m} samples, bin spacing {:.4}) is too short to resolve omega = {omega}: lengthen the run",
            w(1)
        )));
    }
    let buf = transform(tail);
    let mag = |k: usize| bin_magnitude(buf[k], m);
    Ok(mag(k - 1) + (mag(k) - mag(k - 1)) * ((omega - w(k - 1)) / (w(k) - w(k - 1))))
}

/// The window a lock-in reads: from the first step at or after `settle` to
/// the last sample that closes a whole number of drive periods.
pub fn lock_in_window(len: usize, dt: f64, omega: f64, settle: f64) -> Result<(usize, usize), Error> {
    let start = ((settle / dt).ceil() as usize).min(len);
    let period = 2.0 * std::f64::consts::PI / omega;
    let avail = (len - start) as f64 * dt;
    let periods = (avail / period).floor();
    if periods < 1.0 {
        return Err(Error::Invalid(format!(
            "the lock-in window after settling ({avail:.4} time units) holds no whole drive period ({period:.4}); lengthen the run or shorten `measurement.settle`"
        )));
    }
    let count = ((periods * period / dt).round() as usize).clamp(1, len - start);
    Ok((start, start + count))
}

/// Lock-in amplitude: a least-squares fit of `a sin(wt) + b cos(wt) + c` to
/// the samples `s[n]` at `t = n dt` over the window; returns `sqrt(a^2+b^2)`.
pub fn lock_in_amplitude(s: &[f64], dt: f64, omega: f64, window: (usize, usize)) -> f64 {
    let (a, b, _) = lock_in_fit(s, dt, omega, window);
    (a * a + b * b).sqrt()
}

/// The fitted `(a, b, c)` of [`lock_in_amplitude`].
pub fn lock_in_fit(s: &[f64], dt: f64, omega: f64, window: (usize, usize)) -> (f64, f64, f64) {
    let (lo, hi) = window;
    // Normal equations of the 3-parameter fit, centred on the window mean for conditioning.
    let mean = s[lo..hi].iter().sum::<f64>() / (hi - lo) as f64;
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for (n, &v) in s.iter().enumerate().take(hi).skip(lo) {
        let t = (omega * dt) * n as f64;
        let basis = [t.sin(), t.cos(), 1.0];
        let v = v - mean;
        for p in 0..3 {
            r[p] += basis[p] * v;
            for q in 0..3 {
                m[p][q] += basis[p] * basis[q];
            }
        }
    }
    let sol = solve3(m, r);
    (sol[0], sol[1], sol[2] + mean)
}

fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> [f64; 3] {
    let mat = nalgebra::Matrix3::from_row_slice(&[
        m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
    ]);
    let rhs = nalgebra::Vector3::new(r[0], r[1], r[2]);
    match mat.lu().solve(&rhs) {
        Some(v) => [v[0], v[1], v[2]],
        None => [0.0, 0.0, 0.0],
    }
}

/// Settings an estimator needs besides the signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorSettings {
    /// Which estimator.
    pub estimator: Estimator,
    /// Time step of the samples.
    pub dt: f64,
    /// The frequency read.
    pub omega: f64,
    /// The angular frequency whose whole periods a lock-in window holds:
    /// `omega` for one sinusoid, the common period's for a drive of
    /// several (over which the other components' sinusoids are orthogonal
    /// to the one read).
    pub base: f64,
    /// Paper estimator: fraction of the run transformed.
    pub window: f64,
    /// Lock-in: settling time.
    pub settle: f64,
}

impl EstimatorSettings {
    /// These settings reading each component of `waveform` in turn.
    pub fn per_component(&self, waveform: &crate::physics::dynamics::Waveform) -> Vec<EstimatorSettings> {
        waveform.components().iter().map(|&(omega, _)| EstimatorSettings { omega, ..*self }).collect()
    }

    /// The amplitude of `s` at the drive frequency under these settings.
    pub fn amplitude(&self, s: &[f64]) -> Result<f64, Error> {
        match self.estimator {
            Estimator::Paper => paper_amplitude(s, self.dt, self.omega, self.window),
            Estimator::LockIn => {
                let w = lock_in_window(s.len(), self.dt, self.base, self.settle)?;
                Ok(lock_in_amplitude(s, self.dt, self.omega, w))
            }
            // A steady orbit's signal: whole periods, read at their own bin.
            Estimator::Steady => {
                let periods = (s.len() as f64 * self.dt * self.omega / (2.0 * std::f64::consts::PI)).round();
                if periods.is_nan() || periods < 1.0 || s.is_empty() {
                    return Err(Error::Invalid(format!(
                        "a steady signal of {} samples of dt = {} holds no whole period of omega = {}",
                        s.len(),
                        self.dt,
                        self.omega
                    )));
                }
                Ok(crate::physics::shooting::amplitude_at_drive(s, periods as usize))
            }
        }
    }
}
