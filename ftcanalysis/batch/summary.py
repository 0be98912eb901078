"""Summary statistics of a sweep: failure rates, RMSE statistics, fault-tolerance envelopes.

A run *fails* when it diverged or its 3-D position RMSE (root of the summed squared x, y, z RMSE)
is above the sweep's ``failure_threshold``. Per controller: failure rate; mean, median and
CVaR95 (mean of the worst 5 %) of the position RMSE of the runs that did not diverge; the
failure rate's exact (Clopper-Pearson) binomial 95 % interval over the runs; with two or more
seeds, a 95 % confidence interval of the mean RMSE over seeds (Student t on the per-seed
values). Per axis,
the failure fraction at each value (over the other axes and the seeds), and the envelope: the
smallest value from which the controller fails no run up to the top of the axis.
"""

import math

import numpy as np

__all__ = ["summarize", "position_rmse_column"]


def position_rmse_column(rows, columns):
    """3-D position RMSE (``rmse_3d``, m) of each row (NaN where missing)."""
    k = columns.index("rmse_3d")
    return np.array([math.nan if r[k] is None else r[k] for r in rows], dtype=float)


def _cvar(values, level=0.95):
    if values.size == 0:
        return math.nan
    worst = np.sort(values)[int(math.floor(level * values.size)):]
    return float(np.mean(worst)) if worst.size else float(np.max(values))


def _ci(per_seed):
    per_seed = np.asarray([v for v in per_seed if np.isfinite(v)], dtype=float)
    if per_seed.size < 2:
        return None
    from scipy import stats

    half = stats.t.ppf(0.975, per_seed.size - 1) * per_seed.std(ddof=1) / math.sqrt(
        per_seed.size)
    return [float(per_seed.mean() - half), float(per_seed.mean() + half)]


def _binomial_ci(failed, runs, level=0.95):
    """Exact (Clopper-Pearson) interval of a failure rate, or None without runs."""
    if runs == 0:
        return None
    from scipy import stats

    ci = stats.binomtest(int(failed), int(runs)).proportion_ci(level, method="exact")
    return [float(ci.low), float(ci.high)]


def summarize(spec, rows, columns):
    """Summary document of a sweep's rows (see the module docstring)."""
    rmse = position_rmse_column(rows, columns)
    status = np.array([r[columns.index("status")] for r in rows], dtype=object)
    ctrl = np.array([r[columns.index("controller")] for r in rows], dtype=object)
    seeds = np.array([r[columns.index("seed")] for r in rows])
    diverged = status != "ok"
    failed = diverged | ~(rmse <= spec.failure_threshold)
    per = {}
    for c in spec.controllers:
        m = ctrl == c
        ok = m & ~diverged
        vals = rmse[ok]
        doc = {
            "runs": int(m.sum()),
            "diverged": int((m & diverged).sum()),
            "failed": int((m & failed).sum()),
            "failure_rate": float((m & failed).sum() / m.sum()) if m.any() else math.nan,
            "rmse_mean": float(vals.mean()) if vals.size else math.nan,
            "rmse_median": float(np.median(vals)) if vals.size else math.nan,
            "rmse_cvar95": _cvar(vals),
        }
        unique_seeds = sorted(set(seeds[m].tolist()))
        doc["failure_rate_ci95"] = _binomial_ci(doc["failed"], doc["runs"])
        doc["rmse_mean_ci95"] = None
        if len(unique_seeds) > 1:
            doc["rmse_mean_ci95"] = _ci([rmse[ok & (seeds == s)].mean()
                                         if (ok & (seeds == s)).any() else math.nan
                                         for s in unique_seeds])
        per[c] = doc
    axes = []
    for key, values in spec.axes:
        entry = {"key": key, "values": [v if isinstance(v, (int, float, str)) else str(v)
                                        for v in values], "failure_fraction": {},
                 "median_rmse": {}, "envelope": {}}
        groups = _groups([(r[columns.index(key)],) for r in rows],
                         [(v,) for v in entry["values"]])
        for c in spec.controllers:
            frac, med = [], []
            for rows_of_value in groups:
                m = rows_of_value[ctrl[rows_of_value] == c]
                frac.append(float(failed[m].mean()) if m.size else math.nan)
                ok = m[~diverged[m]]
                med.append(float(np.median(rmse[ok])) if ok.size else math.nan)
            entry["failure_fraction"][c] = frac
            entry["median_rmse"][c] = med
            entry["envelope"][c] = _envelope(entry["values"], frac)
        axes.append(entry)
    grid = None
    if len(spec.axes) >= 2:
        (k0, v0), (k1, v1) = spec.axes[0], spec.axes[1]
        c0, c1 = columns.index(k0), columns.index(k1)
        grid = {"keys": [k0, k1], "failure_fraction": {}}
        groups = _groups([(r[c0], r[c1]) for r in rows], [(a, b) for a in v0 for b in v1])
        for c in spec.controllers:
            cells = []
            for rows_of_cell in groups:
                m = rows_of_cell[ctrl[rows_of_cell] == c]
                cells.append(float(failed[m].mean()) if m.size else math.nan)
            grid["failure_fraction"][c] = [cells[i * len(v1):(i + 1) * len(v1)]
                                           for i in range(len(v0))]
    units = {"failure_threshold": "m", "controllers": {
        "rmse_mean": "m", "rmse_median": "m", "rmse_cvar95": "m", "rmse_mean_ci95": "m",
        "failure_rate": "fraction of runs", "failure_rate_ci95": "fraction of runs"},
        "axes": {"median_rmse": "m", "failure_fraction": "fraction of runs"}}
    return {"name": spec.name, "failure_threshold": spec.failure_threshold,
            "runs": len(rows), "controllers": per, "axes": axes, "grid": grid, "units": units}


def _groups(keys, wanted):
    """For each of ``wanted``, the indices (ascending) of the ``keys`` equal to it.

    One pass over the rows (a dictionary of the distinct keys) instead of one per wanted value;
    equal by ``==`` as before (a key that equals no wanted value belongs to no group).
    """
    where, odd = {}, []
    for i, key in enumerate(keys):
        try:
            where.setdefault(key, []).append(i)
        except TypeError:                   # unhashable: compared one by one
            odd.append(i)
    groups = []
    for w in wanted:
        try:
            found = list(where.get(w, ()))
        except TypeError:
            found = [i for key, rows in where.items() if key == w for i in rows]
        found += [i for i in odd if keys[i] == w]
        groups.append(np.asarray(sorted(found), dtype=np.intp))
    return groups


def _envelope(values, fractions):
    """Smallest axis value from which no run fails up to the top of the axis (numeric axes)."""
    if not all(isinstance(v, (int, float)) for v in values):
        return None
    order = np.argsort(values)
    lowest = None
    for k in order[::-1]:
        if fractions[k] == 0:
            lowest = values[k]
        else:
            break
    return lowest
