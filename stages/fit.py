"""fit: one exact GP per state dimension on s = [x; u][gp_inputs], targets Δx = x_next − x.

With ``model.affine_mean_gp``, a second GP with an affine prior mean (closed-loop model
``gp_affine``; ``model.gp_affine_mean``: ``affine``, its weights integrated out and lengthscales
bounded relative to the data's spread, or ``least_squares``, the affine baseline's line held fixed
(a wrapped angle by its first harmonic) and the kernel fitted on its residuals, lengthscales
bounded on both sides). For a dataset with ``sparse_gp``,
a sparse GP on every collected transition with the clustered rows as inducing points, started
from the GP's hyperparameters (``gp_sparse``; ``model.sparse_hypers``, pipeline/gp/sparse.py). With ``system.residual_gp``, a GP
of the analytic model's residual x_next − F(x, u) (``gp_residual``; prior mean ``model.residual_mean``). Beside them, the affine
least-squares baseline Δx ≈ W s + b on the same points and layout
(``model.affine_ridge``), so every experiment can say what a line already does. With
``model.gp_select`` (and the affine-mean GP), ``gp_select``: a copy of the GP or the affine-mean
GP record, whichever has the lower one-step error on the collected transitions the clustering
left out, or, with too few of them, the lower leave-one-out error on the training rows
(pipeline/model_selection.py), its meta ``selection`` saying which and why.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from pipeline.config import LEARNED_MODELS, SELECT_CANDIDATES, GPMean, lengthscale_bounds
from pipeline.errors import ArtifactError
from pipeline.gp.sparse import SparseSettings
from pipeline.gp.training import LAYOUT_KEYS, fit_record, sparse_exact_check, sparse_record
from pipeline.linear_model import fit_affine
from pipeline.model_selection import LOO_CRITERION, left_out_rows, select_model
from pipeline.records import AffineModel, GPModel
from stages import factories

log = logging.getLogger(__name__)


def _residual_of(cfg) -> dict:
    """The analytic model a residual GP corrects (its RK4 map over each dataset's period)."""
    sc = cfg.system
    return {"model": sc.model, "params": factories.plain(sc.params), "substeps": factories.true_model_substeps(cfg)}


def run(cfg) -> None:
    factories.pin_threads(cfg.model.threads)
    system, catalog = factories.coordinates(cfg), factories.catalog(cfg)
    gps = [("gp", catalog.gp_model, str(cfg.model.mean), None)]
    if cfg.model.affine_mean_gp:
        gps.append(("gp_affine", catalog.gp_affine_model, str(cfg.model.gp_affine_mean), None))
    if cfg.system.residual_gp:
        gps.append(("gp_residual", catalog.gp_residual_model, str(cfg.model.residual_mean), _residual_of(cfg)))
    for name in cfg.system.datasets:
        ds = factories.dataset_config(cfg, name)
        src = catalog.clustered(name)
        data = factories.read_transitions(cfg, src)
        x, u, x_next = data.x, data.u, data.x_next
        config = {"seed": cfg.seed, "gp_inputs": list(ds.gp_inputs), "gp_outputs": factories.plain(ds.gp_outputs)}
        by_model = {}  # the fitted GP records gp_select chooses from
        for model, path, mean, residual_of in gps:
            record = fit_record(x, u, x_next, system, list(ds.gp_inputs), factories.plain(ds.gp_outputs), ds.period,
                                factories.fit_settings(cfg, mean, name), name, residual_of)
            out = path(name)
            extra = {} if residual_of is None else {"residual_of": residual_of}
            record.write(out, config={"model": {**factories.plain(cfg.model), "mean": mean}, **config, **extra},
                         inputs=[src])
            what = f"{mean} mean" + ("" if residual_of is None else f", residual of {residual_of['model']}")
            log.info(f"fit: {name}: {len(record.s)} points, {what}, "
                     f"-mll/pt {np.round(record.meta['neg_mll_per_point'], 3).tolist()} -> {out}")
            if residual_of is None and mean == str(cfg.model.mean):
                s, y, meta, exact = record.s, record.y, record.meta, record
            by_model[model] = record
        if "gp_select" in factories.fitted_models(cfg, name):
            _write_selection(cfg, catalog, system, name, data, by_model, config)
        layout = {k: meta[k] for k in LAYOUT_KEYS}
        affine = fit_affine(s, y, cfg.model.affine_ridge)
        out = catalog.affine_model(name)
        AffineModel(s, y, {**layout, "fit": affine.to_dict(), "ridge": cfg.model.affine_ridge}).write(
            out, config={"affine_ridge": cfg.model.affine_ridge, **config}, inputs=[src])
        log.info(f"fit: {name}: affine least squares (ridge {cfg.model.affine_ridge:g}) -> {out}")
        if ds.sparse_gp:
            _fit_sparse(cfg, catalog, name, data, exact, config)
        _remove_stale(cfg, name)


def _remove_stale(cfg, name: str) -> None:
    """Delete dataset ``name``'s records of the learned models this config does not fit (left by
    an earlier run with other settings), so the fit folder holds only this fit's models."""
    fitted = factories.fitted_models(cfg, name)
    for model in (m for m in LEARNED_MODELS if m not in fitted):
        path = factories.fitted_model_path(cfg, model, name)
        if path.exists():
            path.unlink()
            log.info(f"fit: {name}: removed {path} ({model} is not fitted with these settings; an earlier run's)")


def _write_selection(cfg, catalog, coords, name: str, kept, records: dict, config: dict) -> None:
    """gp_select of dataset ``name``: the record of gp or gp_affine with the lower one-step error on
    the collected rows the clustering left out, or with too few of them the lower leave-one-out
    error on the training rows (``model.select_loo``; pipeline/model_selection.py), meta ``selection``."""
    m = cfg.model
    src = catalog.transitions(name, reading=True)
    collected = factories.read_transitions(cfg, src)
    rows = left_out_rows(len(collected), _inducing_rows(collected, kept, src))
    dynamics = {n: records[n].dynamics() for n in SELECT_CANDIDATES}
    training = {n: (dynamics[n].posterior, records[n].y) for n in SELECT_CANDIDATES} if m.select_loo else None
    selection = select_model(dynamics, collected.x[rows], collected.u[rows], collected.x_next[rows],
                             coords.angle_indices, min_left_out=m.select_min_left_out,
                             fallback=str(m.select_fallback), training=training)
    chosen = records[selection.chosen]
    record = GPModel(chosen.s, chosen.y, {**chosen.meta, "selection": selection.to_dict()})
    out = catalog.gp_select_model(name)
    record.write(out, config={"model": {**factories.plain(m), "mean": chosen.meta["mean"]}, **config},
                 inputs=[catalog.clustered(name), src])
    scores = ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} —" for k, v in selection.scores.items())
    what = (f"leave-one-out error on {len(chosen.s)} training rows" if selection.criterion == LOO_CRITERION
            else f"left-out one-step error over {selection.n_left_out} transitions")
    log.info(f"fit: {name}: gp_select = {selection.chosen} ({selection.reason}; {what}: {scores}) -> {out}")


def _inducing_rows(collected, kept, path) -> np.ndarray:
    """The positions in the collected set of the rows the clustering kept (by source_row)."""
    position = {int(r): i for i, r in enumerate(collected.source_row)}
    missing = [int(r) for r in kept.source_row if int(r) not in position]
    if missing:
        raise ArtifactError(f"{path}: source rows {missing[:5]} are not in the collected transitions")
    return np.array([position[int(r)] for r in kept.source_row], dtype=np.int64)


def _fit_sparse(cfg, catalog, name: str, kept, exact, config: dict) -> None:
    """The sparse GP of dataset ``name``: every collected transition, inducing points the kept rows."""
    m = cfg.model
    src = catalog.transitions(name, reading=True)
    collected = factories.read_transitions(cfg, src)
    settings = SparseSettings(hypers=str(m.sparse_hypers), max_iter=m.sparse_max_iter, noise_floor=m.noise_floor,
                              workers=m.workers, lengthscale_bounds=lengthscale_bounds(m, GPMean.constant.value))
    started = time.perf_counter()
    record = sparse_record(collected.x, collected.u, collected.x_next, _inducing_rows(collected, kept, src), exact,
                           settings)
    seconds = time.perf_counter() - started
    if m.sparse_exact_check > 0:
        checked = time.perf_counter()
        record.meta["sparse"]["exact_check"] = sparse_exact_check(record, m.sparse_exact_check, m.workers)
        seconds_check = time.perf_counter() - checked
    out = catalog.gp_sparse_model(name)
    record.write(out, config={"model": factories.plain(m), **config}, inputs=[src, catalog.clustered(name)])
    sp = record.meta["sparse"]
    check = sp.get("exact_check")
    against = ("" if check is None else f"; against the exact GP at {check['points']} inputs ({seconds_check:.1f} s): "
               f"mean RMS/std {max(check['mean_rmse_over_std']):.2e}, Jacobian {max(check['jacobian_relative']):.2e} "
               "(worst output)")
    log.info(f"fit: {name}: sparse GP on {sp['n_train']} transitions, {sp['n_inducing']} inducing points, "
             f"hyperparameters {sp['hypers']} in {seconds:.1f} s, -bound/pt "
             f"{np.round(sp['neg_bound_per_point'], 3).tolist()}{against} -> {out}")
