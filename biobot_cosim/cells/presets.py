"""Phenotype presets of the LandCardiomyocyte cell model: named sets of its parameters.

Ventricular and atrial phenotypes of the paper (Tables 4-7). The paper's atrial kinetics
disagree between its Table 4 (tau_ttp 52 ms, tau_decay 135 ms) and Table 7 (40 ms, 100 ms);
both are kept under their own names (docs/modelling-choices.md says which the paper
conditions use and why). ``none`` sets nothing: for cell models other than LandCardiomyocyte.
"""

from __future__ import annotations

PRESETS: dict[str, dict[str, float]] = {
    "none": {},
    "ventricular": {"T_ref": 9.2, "tau_ttp": 0.080, "tau_decay": 0.200},
    "atrial": {"T_ref": 4.7, "tau_ttp": 0.052, "tau_decay": 0.135},
    "atrial_table7": {"T_ref": 4.7, "tau_ttp": 0.040, "tau_decay": 0.100},
}
