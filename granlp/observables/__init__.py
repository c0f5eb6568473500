"""Observables of the force networks (paper sections 4 to 7).

Each observable accumulates over many networks (``obs.accumulate(networks)``),
streams (its state is a few additive arrays, never the networks), merges across
workers (``obs.merge(other)``), and exposes its estimates with delete-one-group
jackknife errors (:mod:`granlp.observables.base`).  Plot helpers take ``ax=None``
and return the Axes.

========================================  =============================================
:class:`ChargeDistribution`                ``P(f)`` over a depth range, tail fit (Fig. 4, eqs. 9-10)
:class:`ChargeFluctuations`                ``sigma_f(z)`` (section 4)
:class:`RedistributionDistribution`        ``Pi(q~)`` (Fig. 5)
:class:`CollectionProfile`                 ``<beta>(f)`` with the ``|Q1-Q2|/(Q1+Q2) > 0.1`` cut (Figs. 7, 9)
:class:`OverloadResponse`                  response to a localized overload, loss ``kappa`` (Figs. 10, 11)
:class:`HeapBaseCharge`                    charge at the base of the heap (Figs. 12, 13)
:class:`StressField`                       stress of eq. (15), fit of eq. (14) (Fig. 14)
:class:`ContactStatus`                     fraction of contacts at the Coulomb limit / open
========================================  =============================================
"""

from .base import DEFAULT_GROUPS, Estimate, Observable, depth_rows, jackknife
from .collection import CollectionProfile, beta_eq11
from .distributions import (
    ChargeDistribution,
    ChargeFluctuations,
    RedistributionDistribution,
    mean_field_cdf,
    mean_field_pdf,
)
from .fits import TailFit, fit_line, fit_stretched_tail
from .contacts import ContactStatus
from .heap import HeapBaseCharge
from .response import OverloadResponse
from .stress import ConstitutiveFit, StressField

__all__ = [
    "Observable",
    "Estimate",
    "jackknife",
    "depth_rows",
    "DEFAULT_GROUPS",
    "ChargeDistribution",
    "ChargeFluctuations",
    "RedistributionDistribution",
    "CollectionProfile",
    "beta_eq11",
    "OverloadResponse",
    "HeapBaseCharge",
    "StressField",
    "ConstitutiveFit",
    "ContactStatus",
    "TailFit",
    "fit_stretched_tail",
    "fit_line",
    "mean_field_pdf",
    "mean_field_cdf",
    "OBSERVABLES",
    "make_observable",
]

#: Command-line names of the observables.
OBSERVABLES = {
    "f": ChargeDistribution,
    "sigma": ChargeFluctuations,
    "pi": RedistributionDistribution,
    "beta": CollectionProfile,
    "response": OverloadResponse,
    "heap": HeapBaseCharge,
    "stress": StressField,
    "contacts": ContactStatus,
}


def make_observable(name, **kwargs):
    """A fresh observable by its command-line name (``f``, ``sigma``, ``pi``, ``beta``,
    ``response``, ``heap``, ``stress``, ``contacts``).

    Parameters
    ----------
    name : str
        Command-line name.
    **kwargs
        Passed to the observable's constructor.

    Returns
    -------
    Observable
        Empty.
    """
    try:
        cls = OBSERVABLES[name]
    except KeyError:
        raise ValueError(f"unknown observable {name!r}; choose from {', '.join(OBSERVABLES)}") from None
    return cls(**kwargs)
