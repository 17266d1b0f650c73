"""Least-squares fitting of candidate effects and their selection on held-out data.

The recording is cut into ``N_BLOCKS`` contiguous blocks; the even ones are for fitting, the
odd ones are held out. Every candidate is fitted by weighted linear least squares on the
state-variable-filtered equations (:mod:`drive_diagnosis.equations`), stacked with weights
``1/sigma_eq`` (the refined nominal residual's rms per equation), so volts and newton-metres
compare. The score of a model on held-out data is the Gaussian log-likelihood
``L = sum_eq n_eff/2 log(SSE_eq / n)``; ``n_eff = n min(1, 2 f_cut dt)`` counts the
independent samples left by the filter. Greedy forward selection adds, while it pays, the
candidate with the largest ``L_before - L_after - PENALTY k`` (``k`` parameters) whose fitted
amplitude is also ``T_MIN`` standard errors from zero; on the induction machine, when no
single candidate pays, two are tried together (:meth:`Selector._best_pair`: two effects that
cancel in part each hide the other). A recording with nothing missing ends after the
refinement of R and L: the answer "nothing missing".
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .effects import Effect, Refinement
from .equations import Context

N_BLOCKS = 8
PENALTY = 4.0       # log-likelihood units per added parameter
T_MIN = 2.0         # fitted amplitude in standard errors (the held-out gain is the main test)
MAX_EFFECTS = 6
MAX_ITERATE = 12   # refits of a fixed-point second pass (Selector._reshaped)


@dataclass
class Design:
    """Filtered regressors of one candidate, per equation."""

    effect: Effect
    cols: dict            # eq name -> (n, k) filtered
    raw: dict             # eq name -> (n, k) unfiltered
    k: int


def design(effect: Effect, ctx: Context) -> Design:
    raw = effect.regressors(ctx)
    cols = {}
    k = 0
    for name, X in raw.items():
        if name not in ctx.eqs:
            continue
        cols[name] = ctx.eqs[name].filt(X, ctx.sig.dt)
        k = X.shape[1]
    return Design(effect, cols, {n: X for n, X in raw.items() if n in ctx.eqs}, k)


@dataclass
class Fit:
    designs: list
    theta: list                 # per design
    sd: list
    resid: dict                 # eq -> filtered residual (all samples)
    score_held: float
    sse_held: dict = field(default_factory=dict)


def block_masks(n: int, n_blocks: int = N_BLOCKS):
    idx = np.arange(n) * n_blocks // n
    train = idx % 2 == 0
    return train, ~train


class Selector:
    """Fits and scores candidate sets on one context."""

    def __init__(self, ctx: Context):
        self.ctx = ctx
        n = ctx.sig.n
        self.train, self.held = block_masks(n)
        self.eq_names = list(ctx.eqs)
        dt = ctx.sig.dt
        # the filtered equations are band-limited to f_cut: fitting every q-th sample (q dt <=
        # 1/(5 f_cut)) loses nothing and saves q times the work
        self.stride = {}
        self.neff = {}
        for e in self.eq_names:
            q = max(1, int(1.0 / (5.0 * ctx.eqs[e].f_cut * dt)))
            s = np.zeros(n, bool)
            s[::q] = True
            self.stride[e] = s
            self.neff[e] = min(1.0, 2.0 * ctx.eqs[e].f_cut * dt * q)
        #: when no single candidate pays, try two together (:meth:`_best_pair`); the induction
        #: machine only (measured there; DC and PMSM keep the single-step selection)
        self.pairs = ctx.sig.machine == "induction"
        if ctx.sig.machine == "induction":
            from .im_effects import IMRefinement
            base = IMRefinement()
        else:
            base = Refinement()
        self.base = [design(base, ctx)] if base.applicable(ctx) else []
        self.w = {e: 1.0 for e in self.eq_names}
        f0 = self.fit(self.base, mask=self.train)
        for e in self.eq_names:
            m = ctx.eqs[e].mask & self.train
            r = f0.resid[e][m]
            self.w[e] = 1.0 / max(float(np.sqrt(np.mean(r ** 2))) if len(r) else 1.0, 1e-12)

    def fit(self, designs: list, mask=None) -> Fit:
        ctx = self.ctx
        mask = self.train if mask is None else mask
        ks = [d.k for d in designs]
        K = sum(ks)
        rows_X, rows_y, rows_e = [], [], []
        for e in self.eq_names:
            eq = ctx.eqs[e]
            m = eq.mask & mask & self.stride[e]
            X = np.zeros((int(m.sum()), K))
            j = 0
            for d in designs:
                if e in d.cols:
                    X[:, j:j + d.k] = d.cols[e][m]
                j += d.k
            rows_X.append(X * self.w[e])
            rows_y.append(eq.yf[m] * self.w[e])
            rows_e.append(np.full(len(X), len(rows_e)))
        X = np.concatenate(rows_X) if rows_X else np.zeros((0, K))
        y = np.concatenate(rows_y) if rows_y else np.zeros(0)
        if K:
            scale = np.sqrt((X ** 2).sum(axis=0))
            scale[scale == 0] = 1.0
            theta_s, *_ = np.linalg.lstsq(X / scale, y, rcond=1e-10)
            theta = theta_s / scale
            r = y - X @ theta
            dof_f = len(y) / max(len(y) - K, 1)
            # the residual variance of each equation, per independent sample (its filter's
            # n_eff): the weights were set on the refined nominal residual, so after an effect
            # is fitted one equation may be far quieter than another, and one pooled variance
            # would lend the noisier equation's scatter to parameters the quieter one carries.
            # Sandwich covariance A^-1 (sum_e s2_e X_e'X_e) A^-1, A = X'X.
            eq_of = np.concatenate(rows_e) if rows_e else np.zeros(0, int)
            Xs = X / scale
            try:
                Ainv = np.linalg.pinv(Xs.T @ Xs)
                B = np.zeros((K, K))
                for j, e in enumerate(self.eq_names):
                    sel = eq_of == j
                    if sel.any():
                        # (floored: the rows are scaled to unit rms of the refined nominal
                        # residual, and an equation an effect explains exactly is not certainty)
                        s2_e = max(float(r[sel] @ r[sel]) / sel.sum(), 1e-12) * dof_f / max(self.neff[e], 1e-6)
                        B += s2_e * (Xs[sel].T @ Xs[sel])
                cov = Ainv @ B @ Ainv
                sd = np.sqrt(np.clip(np.diag(cov), 0, None)) / scale
                sd[sd <= 0] = np.inf
            except np.linalg.LinAlgError:
                sd = np.full(K, np.inf)
        else:
            theta = np.zeros(0)
            sd = np.zeros(0)
        thetas, sds = [], []
        j = 0
        for d in designs:
            thetas.append(theta[j:j + d.k])
            sds.append(sd[j:j + d.k])
            j += d.k
        resid = {}
        for e in self.eq_names:
            r = ctx.eqs[e].yf.copy()
            for d, th in zip(designs, thetas):
                if e in d.cols:
                    r -= d.cols[e] @ th
            resid[e] = r
        score, sse = self._score(resid, self.held)
        return Fit(designs, thetas, sds, resid, score, sse)

    def _score(self, resid: dict, mask) -> tuple[float, dict]:
        L = 0.0
        sse = {}
        for e in self.eq_names:
            m = self.ctx.eqs[e].mask & mask & self.stride[e]
            n = int(m.sum())
            if n == 0:
                continue
            s = float(np.mean(resid[e][m] ** 2))
            sse[e] = s
            L += 0.5 * n * self.neff[e] * np.log(max(s, 1e-300))
        return L, sse

    def raw_residual(self, designs: list, thetas: list) -> dict:
        """Unfiltered residual of every equation less the designs' terms, ``y - sum Phi theta``
        (the equation error of that model, period by period)."""
        out = {}
        for e, eq in self.ctx.eqs.items():
            r = eq.y.copy()
            for d, th in zip(designs, thetas):
                if e in d.raw:
                    r -= d.raw[e] @ th
            out[e] = r
        return out

    def _reshaped(self, chosen: list, d: Design, f: Fit) -> tuple[Design, Fit]:
        """Second pass of a candidate whose regressor depends on its own size (an effect with
        ``reshaped(theta, ctx, resid)``: the DC winding heat, the PMSM dead time's signs and
        saturation's atan shape): rebuild the regressors from the first
        fit, refit each with the same other designs, and keep the refit with the best
        held-out score in place of the first pass. The effect also gets ``resid``, the
        unfiltered residual of the others (:meth:`raw_residual`; the PMSM dead time's signs)."""
        rs = getattr(d.effect, "reshaped", None)
        best = None
        resid = self.raw_residual(f.designs[:-1], f.theta[:-1]) if rs is not None else None
        for e2 in (rs(f.theta[-1], self.ctx, resid=resid) if rs is not None else []):
            d2 = design(e2, self.ctx)
            f2 = self.fit(chosen + [d2])
            # a second pass that is a fixed point (``iterate``: the PMSM saturation's atan
            # shape) is refitted until it has converged
            for _ in range(MAX_ITERATE):
                nxt = getattr(e2, "iterate", None)
                e3 = nxt(f2.theta[-1], self.ctx) if nxt is not None else None
                if e3 is None:
                    break
                e2 = e3
                d2 = design(e2, self.ctx)
                f2 = self.fit(chosen + [d2])
            if best is None or f2.score_held < best[1].score_held:
                best = (d2, f2)
        return best or (d, f)

    def _best_pair(self, designs: list, chosen: list, used_names: set, current: Fit):
        """Two candidates added together, when no single one pays (:meth:`select`): the
        best ``(net, (d1, d2), fit)`` with ``net = L_before - L_after - PENALTY (k1 + k2) > 0``
        and both amplitudes ``T_MIN`` standard errors from zero, or None.

        Why: two effects whose signatures cancel in part on the recording (the IM's nominal
        inertia a few % off and a small friction: the mechanical equation's segments between
        reversals hold ``dJ domega/dt`` and ``dT_c sg(omega)`` with opposite signs) each leave
        the other's share in the residual, so neither pays alone while both together do
        (held-out gain 12-21 for two parameters on the hard IM cases). Effects refitted on their
        own size (``reshaped``) are left to the single steps, and so are two candidates
        without an equation in common.
        """
        pool = [d for d in designs if d.effect.name not in used_names
                and getattr(d.effect, "reshaped", None) is None]
        best = None
        for i, d1 in enumerate(pool):
            for d2 in pool[i + 1:]:
                # (the same effect twice, or two that share no equation: those cannot cancel)
                if d1.effect.name == d2.effect.name or not set(d1.cols) & set(d2.cols):
                    continue
                f = self.fit(chosen + [d1, d2])
                net = current.score_held - f.score_held - PENALTY * (d1.k + d2.k)
                if net <= 0 or (best is not None and net <= best[0]):
                    continue
                if d1.effect.tstat(f.theta[-2], f.sd[-2]) > T_MIN and d2.effect.tstat(f.theta[-1], f.sd[-1]) > T_MIN:
                    best = (net, (d1, d2), f)
        return best

    def select(self, cands: list[Effect], log: list | None = None):
        """Greedy forward selection; returns (final Fit on all data, ranked candidate table)."""
        ctx = self.ctx
        designs = [design(c, ctx) for c in cands]
        designs = [d for d in designs if d.k > 0 and d.cols]
        chosen = list(self.base)
        current = self.fit(chosen)
        table = {}
        used_names: set = set()
        for _ in range(MAX_EFFECTS):
            best = None
            for d in designs:
                if d.effect.name in used_names:
                    continue
                f = self.fit(chosen + [d])
                d, f = self._reshaped(chosen, d, f)
                gain = current.score_held - f.score_held
                th, sd = f.theta[-1], f.sd[-1]
                tstat = d.effect.tstat(th, sd)
                net = gain - PENALTY * d.k
                row = table.get(d.effect.key)
                if row is None or row["step"] < len(chosen):
                    table[d.effect.key] = {"effect": d.effect, "gain": gain, "net": net, "tstat": tstat,
                                           "k": d.k, "step": len(chosen), "improvement": _improv(current, f)}
                if net > 0 and tstat > T_MIN and (best is None or net > best[0]):
                    best = (net, d, f)
            if best is None and self.pairs and len(chosen) - len(self.base) + 2 <= MAX_EFFECTS:
                pair = self._best_pair(designs, chosen, used_names, current)
                if pair is not None:
                    net, ds, f = pair
                    for d in ds:
                        chosen.append(d)
                        used_names.add(d.effect.name)
                        table[d.effect.key]["selected"] = True
                    if log is not None:
                        log.append(f"selected {' + '.join(d.effect.key for d in ds)} together: log-likelihood "
                                   f"gain {net + PENALTY * sum(d.k for d in ds):.1f} on held-out data "
                                   f"({sum(d.k for d in ds)} parameter(s)); neither paid alone")
                    current = f
                    continue
            if best is None:
                break
            _, d, f = best
            chosen.append(d)
            used_names.add(d.effect.name)
            table[d.effect.key]["selected"] = True
            if log is not None:
                log.append(f"selected {d.effect.key}: log-likelihood gain {best[0] + PENALTY * d.k:.1f} "
                           f"on held-out data ({d.k} parameter(s))")
            current = f
        final = self.fit(chosen, mask=np.ones(ctx.sig.n, bool))
        held_fit = current
        return final, held_fit, chosen, table


def _improv(before: Fit, after: Fit) -> float:
    """Held-out rms ratio before/after in the equation that improved most."""
    best = 1.0
    for e, s in after.sse_held.items():
        b = before.sse_held.get(e)
        if b and s > 0:
            best = max(best, float(np.sqrt(b / s)))
    return best


def drop_one_improvement(sel: Selector, chosen: list, i: int) -> float:
    """Held-out rms ratio of the model without ``chosen[i]`` to the full model."""
    full = sel.fit(chosen)
    without = sel.fit(chosen[:i] + chosen[i + 1:])
    return _improv(without, full)
