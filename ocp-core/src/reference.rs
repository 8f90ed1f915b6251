//! Time-indexed reference trajectories, linearly interpolated.

use crate::error::OcpError;

/// Reference samples `(t_i, x_i, u_i)`; between samples the reference is linearly interpolated,
/// outside them it is held at the first or last sample. An empty reference is zero.
///
/// # Examples
/// ```
/// use ocp_core::ReferenceTrajectory;
/// let r = ReferenceTrajectory::new(1, 0, vec![0.0, 2.0], vec![0.0, 4.0], vec![]).unwrap();
/// let mut x = [0.0];
/// r.interpolate(0.5, &mut x, &mut []);
/// assert_eq!(x, [1.0]);
/// r.interpolate(9.0, &mut x, &mut []);
/// assert_eq!(x, [4.0]);
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReferenceTrajectory {
    nx: usize,
    nu: usize,
    times: Vec<f64>,
    states: Vec<f64>,
    inputs: Vec<f64>,
}

impl ReferenceTrajectory {
    /// Samples at strictly increasing `times`, `states` stored sample after sample (`nx` each),
    /// `inputs` likewise (`nu` each, or empty for a zero input reference).
    ///
    /// # Errors
    /// When lengths do not match, times do not increase, or a value is not finite.
    pub fn new(
        nx: usize,
        nu: usize,
        times: Vec<f64>,
        states: Vec<f64>,
        inputs: Vec<f64>,
    ) -> Result<Self, OcpError> {
        let mut r = Self {
            nx,
            nu,
            ..Self::default()
        };
        r.set(&times, &states, &inputs)?;
        Ok(r)
    }

    /// A reference constant in time.
    ///
    /// # Errors
    /// When a value is not finite.
    pub fn constant(x: &[f64], u: &[f64]) -> Result<Self, OcpError> {
        Self::new(x.len(), u.len(), vec![0.0], x.to_vec(), u.to_vec())
    }

    /// Replaces the samples, reusing the storage (no allocation when the number of samples
    /// does not grow). Dimensions stay those given at construction.
    ///
    /// # Errors
    /// As [`ReferenceTrajectory::new`]; the reference is unchanged on error.
    pub fn set(&mut self, times: &[f64], states: &[f64], inputs: &[f64]) -> Result<(), OcpError> {
        let n = times.len();
        // Sizes that overflow cannot match any slice's length.
        let need_states = n.checked_mul(self.nx);
        if need_states != Some(states.len()) {
            return Err(OcpError::invalid(
                "reference states",
                format!(
                    "need {} samples x {} values, got {}",
                    n,
                    self.nx,
                    states.len()
                ),
            ));
        }
        let need_inputs = n.checked_mul(self.nu);
        if !(inputs.is_empty() || need_inputs == Some(inputs.len())) {
            return Err(OcpError::invalid(
                "reference inputs",
                format!(
                    "need 0 or {} samples x {} values, got {}",
                    n,
                    self.nu,
                    inputs.len()
                ),
            ));
        }
        // Non-finite values first: a NaN time would otherwise read as times out of order.
        for (what, values) in [
            ("reference times", times),
            ("reference states", states),
            ("reference inputs", inputs),
        ] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(OcpError::invalid(
                    what,
                    format!("has a non-finite value at index {i}: {}", values[i]),
                ));
            }
        }
        if let Some(i) = times.windows(2).position(|w| w[1] <= w[0]) {
            return Err(OcpError::invalid(
                "reference times",
                format!(
                    "must increase strictly: sample {} at {} follows {}",
                    i + 1,
                    times[i + 1],
                    times[i]
                ),
            ));
        }
        self.times.clear();
        self.times.extend_from_slice(times);
        self.states.clear();
        self.states.extend_from_slice(states);
        self.inputs.clear();
        self.inputs.extend_from_slice(inputs);
        Ok(())
    }

    /// State dimension.
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Input dimension.
    pub fn nu(&self) -> usize {
        self.nu
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether there are no samples (the reference is zero).
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// Writes the reference at time `t` into `x` (and `u` unless it is empty). Before the first
    /// sample (and for a `t` that is NaN) the first sample, after the last one the last.
    pub fn interpolate(&self, t: f64, x: &mut [f64], u: &mut [f64]) {
        let n = self.times.len();
        if n == 0 {
            x.fill(0.0);
            u.fill(0.0);
            return;
        }
        // segment i..i+1 and weight of the upper sample
        // A NaN `t` takes the first sample too: the search below would have turned it into an
        // index below zero.
        let (i, w) = if t.is_nan() || t <= self.times[0] || n == 1 {
            (0, 0.0)
        } else if t >= self.times[n - 1] {
            (n - 1, 0.0)
        } else {
            let i = self.times.partition_point(|&ti| ti <= t) - 1;
            (i, (t - self.times[i]) / (self.times[i + 1] - self.times[i]))
        };
        let lerp = |data: &[f64], dim: usize, out: &mut [f64]| {
            for (j, o) in out.iter_mut().enumerate().take(dim) {
                let a = data[i * dim + j];
                *o = if w > 0.0 {
                    a + w * (data[(i + 1) * dim + j] - a)
                } else {
                    a
                };
            }
        };
        lerp(&self.states, self.nx, x);
        if self.inputs.is_empty() {
            u.fill(0.0);
        } else if !u.is_empty() {
            lerp(&self.inputs, self.nu, u);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_holds_the_ends_and_takes_a_nan_time_as_the_start() {
        let r = ReferenceTrajectory::new(
            1,
            1,
            vec![0.0, 1.0, 3.0],
            vec![0.0, 2.0, 6.0],
            vec![1.0, 3.0, 5.0],
        )
        .unwrap();
        let at = |t: f64| {
            let (mut x, mut u) = ([0.0], [0.0]);
            r.interpolate(t, &mut x, &mut u);
            (x[0], u[0])
        };
        assert_eq!(at(0.5), (1.0, 2.0));
        assert_eq!(at(2.0), (4.0, 4.0));
        assert_eq!(at(-1.0), (0.0, 1.0));
        assert_eq!(at(7.0), (6.0, 5.0));
        assert_eq!(at(f64::NAN), (0.0, 1.0));
        assert_eq!(at(f64::INFINITY), (6.0, 5.0));
        assert_eq!(at(f64::NEG_INFINITY), (0.0, 1.0));
    }
}
