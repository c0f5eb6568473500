"""The one verification step every backend's answer goes through.

Whatever backend produced a :class:`~granlp.lp.backends.RawSolution`,
:func:`check_result` turns it into an :class:`~granlp.lp.LPResult` only after granlp
has checked it with its own equations (scipy's ``linprog`` does the same in its
``_check_result``):

- an optimum is recomputed forward from its ``p`` values (:func:`granlp.lp.rebuild.rebuild`)
  and the network passes the shared checker (:func:`granlp.check.check`);
  a purified (interior point) or polished (basic solution) vertex is tried first
  (:func:`granlp.lp.purify.purify`), then the solver's own point;
- an infeasibility claim carries row multipliers that must verify as a Farkas
  certificate against granlp's own matrices (:func:`granlp.lp.certificate.verify_certificate`);
- anything else is an error.
"""

import numpy as np

from ..errors import SolverError
from .certificate import Certificate, verify_certificate
from .result import LPResult

__all__ = ["check_result", "certificate_from_ray"]


def certificate_from_ray(program, ray, source):
    """The multipliers ``ray`` of the scaled standard-form rows as a verified :class:`Certificate`.

    Parameters
    ----------
    program : granlp.lp.LinearProgram
    ray : numpy.ndarray, shape (n_rows,)
        Multipliers of the rows of :meth:`~granlp.lp.LinearProgram.standard_form`
        (equilibrium rows, then extra rows), in its scaled units.
    source : str
        The backend's name (for the record).

    Returns
    -------
    Certificate
        With its :class:`~granlp.lp.certificate.CertificateCheck` in ``check``.
    """
    F = program.formulation
    y_phys = np.asarray(ray, dtype=float) * program.standard_form()["row_scale"]
    cert = Certificate(y_eq=y_phys[: F.n_eq], y_extra=y_phys[F.n_eq:], source=source)
    verify_certificate(program, cert)
    return cert


def _candidates(program, raw, res):
    """Points to check, in order: ``(label, make point, is a vertex)``."""
    x_solver = program.to_physical(raw.x)
    points = []  # (label, physical point, is a vertex)
    if not raw.vertex and program.purify_ipm and raw.reduced_costs is not None:
        u_v, pinfo = program.purify(raw.x, raw.reduced_costs)
        res.info.update(pinfo)
        if u_v is not None:
            points.append(("purified", program.to_physical(u_v), True))
    elif raw.vertex and raw.zero_set is not None:
        # HiGHS's basic solution can carry row residuals of 1e-8: recompute it exactly
        u_v, pinfo = program.purify(raw.x, zero=raw.zero_set)
        res.info.update({"polish": pinfo.get("purify"), "polish_time": pinfo.get("purify_time")})
        if u_v is not None:
            points.append(("polished", program.to_physical(u_v), True))
    points.append(("solver", x_solver, raw.vertex))
    out = []
    for name, xp, is_v in points:
        # a vertex's p sit at interval ends: rebuild it as is first; an interior point clamped
        out += [(f"{name}-rebuilt", lambda xp=xp, is_v=is_v: program.rebuild(xp, clamp=not is_v), is_v),
                (f"{name}-rebuilt-clamped", lambda xp=xp: program.rebuild(xp, clamp=True), is_v),
                (name, lambda xp=xp: xp, is_v)]
    return x_solver, out


def _check_optimal(program, raw, res, check):
    """Fill ``res`` from an optimum: the first candidate point that passes the shared checker."""
    from ..check import check as run_check
    from ..network import Networks

    F = program.formulation
    x_solver, candidates = _candidates(program, raw, res)
    x, rep = None, None
    for label, make, is_v in candidates:
        xc = make()
        if not check:
            x = xc
            break
        nets = Networks(program.problem, *F.to_arrays(xc), sampler="lp-vertex")
        rep = run_check(nets)
        if rep.ok:
            x = xc
            res.network = nets
            res.info["check_max_residual"] = max(rep.max_residual.values())
            break
    if x is None:
        raise SolverError(f"{res.backend} optimum fails the shared checker: {rep}", res.raw_status)
    res.vertex = bool(is_v)
    res.info["point"] = label
    res.x = x
    res.objective = float(program.objective_vector() @ x)
    res.info["lp_objective"] = float(program.objective_vector() @ x_solver)
    res.info["rebuild_change"] = float(np.max(np.abs(x - x_solver) / F.col_scale, initial=0.0))
    res.n_active, res.n_open = program.count_active(x, 1e-9 if res.vertex else 1e-6)


def check_result(program, raw, elapsed=0.0, check=True, raise_on_error=True):
    """Verify a backend's raw answer for ``program`` (see the module docstring).

    Parameters
    ----------
    program : granlp.lp.LinearProgram
        The program as it was when the backend solved it.
    raw : RawSolution
    elapsed : float
        Seconds the backend took (recorded in the result).
    check : bool
        Pass the optimum through the shared checker (default True; False only for
        measurements of the solver alone).
    raise_on_error : bool
        Raise :class:`~granlp.SolverError` when the answer does not verify (default);
        otherwise return an ``error`` result saying why.

    Returns
    -------
    LPResult
        ``optimal``: ``x`` rebuilt exactly and checked (``network``), ``info["point"]``
        says which candidate was kept; ``infeasible``: a verified ``certificate``.

    Raises
    ------
    SolverError
        An infeasibility claim without a certificate that verifies, an optimum that
        fails the shared checker, or a solver error.
    """
    res = LPResult(status=raw.status, raw_status=raw.raw_status, backend=program.backend_name,
                   iterations=int(raw.iterations), time=elapsed, vertex=bool(raw.vertex), info=dict(raw.info))
    try:
        if res.status == "optimal":
            _check_optimal(program, raw, res, check)
        elif res.status == "infeasible":
            if raw.ray is None:
                raise SolverError(f"{res.backend} reports infeasible without a certificate", res.raw_status)
            cert = certificate_from_ray(program, raw.ray, res.backend)
            if not cert.check.ok:
                raise SolverError(f"{res.backend} reports infeasible but its certificate does not verify: {cert.check}",
                                  res.raw_status)
            res.certificate = cert
        elif res.status == "error":
            raise SolverError(f"{res.backend} failed: {res.raw_status}", res.raw_status)
    except SolverError as e:
        if raise_on_error:
            raise
        res.status = "error"
        res.info["error"] = str(e)
        res.x = res.network = res.certificate = None
    return res
