//! The shooting corrector: unknowns x(0), closure x(2π) − x(0); chord iterations on
//! plain flows first, Newton on the variational equations as the fallback.

use super::*;

/// Shooting: unknowns x(0); the corrector runs chord iterations on plain flows first.
pub(super) struct ShootingCorrector<'a, M: BeamModel> {
    pub(super) model: &'a M,
    pub(super) base: &'a Excitation,
    pub(super) s: &'a ContinuationSettings,
    pub(super) int: Dopri5,
    pub(super) evaluations: usize,
}

impl<M: BeamModel> OrbitCorrector for ShootingCorrector<'_, M> {
    type Solution = Evaluated;

    fn first(&mut self, exc: &Excitation) -> Result<(Vec<f64>, usize), ModelError> {
        let zero = vec![0.0; 2 * self.model.n_modes()];
        let o = periodic_orbit(self.model, exc, &zero, &self.s.shooting)?;
        Ok((o.x0, o.iterations))
    }

    fn evaluate(&mut self, y: &[f64]) -> Result<Evaluated, ModelError> {
        let ev = evaluate(
            self.model,
            self.base,
            self.s,
            Mesh::Adaptive,
            y,
            &mut self.int,
        )?;
        self.evaluations += ev.flow.stats.evaluations;
        Ok(ev)
    }

    fn extended_jacobian(&self, sol: &Evaluated) -> DMatrix<f64> {
        extended_jacobian(&sol.flow, self.s.parameter_scale)
    }

    fn correct(
        &mut self,
        ypred: &[f64],
        t: &DVector<f64>,
        h: f64,
        last_jext: &DMatrix<f64>,
    ) -> Result<(Vec<f64>, Evaluated, usize), String> {
        let (model, base, s) = (self.model, self.base, self.s);
        let int = &mut self.int;
        let m = ypred.len() - 1;
        let mut yk = ypred.to_vec();
        let mut reason = String::new();
        // Chord iterations with plain flows: the previous point's bordered Jacobian,
        // improved by Broyden's rank-one update after every step, which turns the chord's
        // linear convergence superlinear without a single variational integration.
        let mut secant_jacobian = bordered(last_jext, t);
        let mut last_step: Option<(DVector<f64>, DVector<f64>)> = None;
        let mut chord_ok = false;
        let mut iterations = 0;
        let mut last_r = f64::INFINITY;
        let mut mesh: Option<Vec<f64>> = None;
        for _ in 0..2 * s.max_corrector_iterations {
            let res = excitation_at(base, s, &yk).and_then(|exc| {
                let m = mesh.as_deref().map(Mesh::Replay).unwrap_or(Mesh::Adaptive);
                shooting_residual(
                    model,
                    &exc,
                    m,
                    &yk[..yk.len() - 1],
                    &s.shooting.tolerances,
                    int,
                )
            });
            let res = match res {
                Ok(r) => r,
                Err(e) => {
                    reason = e.to_string();
                    break;
                }
            };
            if mesh.is_none() {
                mesh = Some(int.steps.clone());
            }
            self.evaluations += int.stats.evaluations;
            let r = inf_norm(&res);
            let arc = arc_offset(&yk, ypred, t);
            if r < s.shooting.closure_tol && arc.abs() < 1e-9 * h.max(1e-3) {
                chord_ok = true;
                break;
            }
            if !r.is_finite() || r > 0.7 * last_r {
                reason = format!("chord corrector stagnated (residual {r:.2e})");
                break;
            }
            last_r = r;
            let g = DVector::from_column_slice(&res).push(arc);
            if let Some((g_before, step)) = &last_step {
                let miss = (&g - g_before) - &secant_jacobian * step;
                secant_jacobian += miss * (step.transpose() / step.norm_squared());
            }
            let Some(dy) = secant_jacobian.clone().lu().solve(&(-&g)) else {
                reason = "singular corrector Jacobian".into();
                break;
            };
            for i in 0..=m {
                yk[i] += dy[i];
            }
            last_step = Some((g, dy));
            iterations += 1;
        }
        if !chord_ok {
            // Full Newton from the predictor, fresh Jacobian at every iterate.
            yk.copy_from_slice(ypred);
        }
        for it in 0..=s.max_corrector_iterations {
            let replay = mesh.as_deref().map(Mesh::Replay).unwrap_or(Mesh::Adaptive);
            let ev = match evaluate(model, base, s, replay, &yk, int) {
                Ok(e) => e,
                Err(e) => {
                    reason = e.to_string();
                    break;
                }
            };
            if mesh.is_none() {
                mesh = Some(int.steps.clone());
            }
            self.evaluations += ev.flow.stats.evaluations;
            let r = inf_norm(&ev.residual);
            let arc = arc_offset(&yk, ypred, t);
            if r < s.shooting.closure_tol && arc.abs() < 1e-9 * h.max(1e-3) {
                return Ok((yk, ev, iterations + it));
            }
            if it == s.max_corrector_iterations {
                reason = format!("corrector did not converge (residual {r:.2e})");
                break;
            }
            let mut g = DVector::from_column_slice(&ev.residual).push(arc);
            g.iter_mut().for_each(|v| *v = -*v);
            let jext = extended_jacobian(&ev.flow, s.parameter_scale);
            let Some(dy) = bordered(&jext, t).lu().solve(&g) else {
                reason = "singular corrector Jacobian".into();
                break;
            };
            for i in 0..=m {
                yk[i] += dy[i];
            }
        }
        Err(reason)
    }

    fn point(
        &mut self,
        y: &[f64],
        sol: &Evaluated,
        arclength: f64,
        tangent_parameter: f64,
        iterations: usize,
    ) -> BranchPoint {
        make_point(
            self.model,
            self.base,
            self.s,
            y,
            &sol.flow,
            arclength,
            tangent_parameter,
            iterations,
        )
    }

    fn evaluations(&self) -> usize {
        self.evaluations
    }
}
