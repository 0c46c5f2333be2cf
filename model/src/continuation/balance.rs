//! The harmonic-balance corrector: unknowns the Fourier coefficients, residual the
//! balance; Newton with the exact Jacobian.

use super::*;

/// Harmonic balance: unknowns the Fourier coefficients; Newton with the exact Jacobian.
pub(super) struct HarmonicCorrector<'a, M: BeamModel> {
    pub(super) hb: HarmonicBalance<'a, M>,
    pub(super) base: &'a Excitation,
    pub(super) s: &'a ContinuationSettings,
}

impl<M: BeamModel> HarmonicCorrector<'_, M> {
    fn linearize(&mut self, y: &[f64]) -> Result<Linearized, ModelError> {
        let exc = excitation_at(self.base, self.s, y)?;
        let lin = self
            .hb
            .linearize(&y[..y.len() - 1], &exc, self.s.parameter)?;
        if !lin.regular {
            return Err(ModelError::SingularMassMatrix);
        }
        Ok(lin)
    }
}

impl<M: BeamModel> OrbitCorrector for HarmonicCorrector<'_, M> {
    type Solution = Linearized;

    fn first(&mut self, exc: &Excitation) -> Result<(Vec<f64>, usize), ModelError> {
        let o = harmonic_orbit(&mut self.hb, exc, None)?;
        Ok((o.coefficients, o.iterations))
    }

    fn evaluate(&mut self, y: &[f64]) -> Result<Linearized, ModelError> {
        self.linearize(y)
    }

    fn extended_jacobian(&self, sol: &Linearized) -> DMatrix<f64> {
        let mut j = sol.jext.clone();
        let last = j.ncols() - 1;
        j.column_mut(last).scale_mut(self.s.parameter_scale);
        j
    }

    fn correct(
        &mut self,
        ypred: &[f64],
        t: &DVector<f64>,
        h: f64,
        last_jext: &DMatrix<f64>,
    ) -> Result<(Vec<f64>, Linearized, usize), String> {
        let m = ypred.len() - 1;
        let tol = self.hb.settings().residual_tol;
        let on_plane = |y: &[f64]| arc_offset(y, ypred, t).abs() < 1e-9 * h.max(1e-3);
        // Broyden iterations first, on value-only residuals, which cost no derivatives:
        // the previous point's bordered Jacobian is factored once and its inverse updated
        // by rank-one factors, H_k = (I + u_{k−1} s_{k−1}ᵀ) ⋯ (I + u_0 s_0ᵀ) H_0. The one
        // linearisation is at the converged point, where tangent and stability need it.
        let chord = bordered(last_jext, t).lu();
        let mut updates: Vec<(DVector<f64>, DVector<f64>)> = Vec::new();
        let apply = |updates: &[(DVector<f64>, DVector<f64>)], x: &DVector<f64>| {
            let mut v = chord.solve(x)?;
            for (u, st) in updates {
                let f = st.dot(&v);
                v.axpy(f, u, 1.0);
            }
            Some(v)
        };
        let mut yk = ypred.to_vec();
        let mut last_r = f64::INFINITY;
        let mut iterations = 0;
        let mut previous: Option<(DVector<f64>, DVector<f64>)> = None;
        for _ in 0..2 * self.s.max_corrector_iterations {
            let Ok(exc) = excitation_at(self.base, self.s, &yk) else {
                break;
            };
            let Ok(res) = self.hb.residual(&yk[..m], &exc) else {
                break;
            };
            let r = inf_norm(&res);
            let arc = arc_offset(&yk, ypred, t);
            if r < tol && on_plane(&yk) {
                if let Ok(lin) = self.linearize(&yk) {
                    if inf_norm(&lin.residual) < tol {
                        return Ok((yk, lin, iterations));
                    }
                }
                break;
            }
            if !r.is_finite() || r > 0.7 * last_r {
                break;
            }
            last_r = r;
            let g = DVector::from_column_slice(&res).push(arc);
            if let Some((g_before, step)) = previous.take() {
                let Some(hy) = apply(&updates, &(&g - &g_before)) else {
                    break;
                };
                let denom = step.dot(&hy);
                if denom.abs() > 1e-300 {
                    updates.push(((&step - &hy) / denom, step));
                }
            }
            let Some(dy) = apply(&updates, &(-&g)) else {
                break;
            };
            for i in 0..=m {
                yk[i] += dy[i];
            }
            previous = Some((g, dy));
            iterations += 1;
        }
        // Newton from the predictor with the exact Jacobian at every iterate.
        let mut yk = ypred.to_vec();
        let mut last_r = f64::INFINITY;
        for it in 0..=self.s.max_corrector_iterations {
            let lin = self.linearize(&yk).map_err(|e| e.to_string())?;
            let r = inf_norm(&lin.residual);
            let arc = arc_offset(&yk, ypred, t);
            if r < tol && on_plane(&yk) {
                return Ok((yk, lin, iterations + it));
            }
            if it == self.s.max_corrector_iterations || !r.is_finite() || (it > 2 && r > last_r) {
                return Err(format!("corrector did not converge (residual {r:.2e})"));
            }
            last_r = r;
            let g = -DVector::from_column_slice(&lin.residual).push(arc);
            let dy = bordered(&self.extended_jacobian(&lin), t)
                .lu()
                .solve(&g)
                .ok_or_else(|| "singular corrector Jacobian".to_string())?;
            for i in 0..=m {
                yk[i] += dy[i];
            }
        }
        unreachable!("the loop returns on its last iteration")
    }

    fn point(
        &mut self,
        y: &[f64],
        sol: &Linearized,
        arclength: f64,
        tangent_parameter: f64,
        iterations: usize,
    ) -> BranchPoint {
        let m = y.len() - 1;
        let lambda = y[m] * self.s.parameter_scale;
        let mut exc = *self.base;
        self.s.parameter.set(&mut exc, lambda);
        let multipliers = floquet_multipliers(&self.hb.monodromy(sol));
        let samples = self.hb.settings().peak_samples;
        let (_, tip) = self.hb.tip_samples(&y[..m], exc.omega, samples);
        let x0 = self.hb.state_at(&y[..m], exc.omega, 0.0);
        BranchPoint {
            coefficients: Some(y[..m].to_vec()),
            ..BranchPoint::new(exc, lambda, x0, multipliers, tip).along(
                arclength,
                tangent_parameter,
                iterations,
            )
        }
    }

    fn evaluations(&self) -> usize {
        self.hb.evaluations
    }
}
