"""The horizon problem's step values: its own blocks and the order of every contributor's
(``model.components.step_blocks``).

The horizon problem owns the measured state, the reference window, the drivetrain's motoring line (filled by the
objective set, which knows its balance), the traction force's and the battery current's lines, the weights and the
plan's current; the objective set (:attr:`ObjectiveSet.step_blocks`), the genset's fuel model
(``FuelModel.step_blocks``) and the engine rule (``EngineRule.step_blocks``) add theirs, in that order.
"""

from __future__ import annotations

from pareto_shev.model.components.step_blocks import StepBlock, StepValues

SPEED_ERROR_0 = StepBlock("ev0", False, "m/s", "the measured speed less the reference's at the step's start")
DISTANCE_ERROR_0 = StepBlock("es0", False, "m", "the measured position less the reference's")
SOC_0 = StepBlock("soc0", False, "1", "the measured SOC")
REF_SPEED_CHANGE = StepBlock("dvd", True, "m/s", "v_d,k+1 - v_d,k: the reference speed's change over step k")
REF_SPEED_NEXT = StepBlock("vd_next", True, "m/s", "v_d,k+1: the reference speed at the end of step k")
MOTORING_0 = StepBlock("a0", True, "kW", "the drivetrain's motoring line P_e + P_b = a0 + au u + av ev: constant")
MOTORING_U = StepBlock("au", True, "kW per m/s^2", "the motoring line's slope in the acceleration")
MOTORING_V = StepBlock("av", True, "kW per m/s", "the motoring line's slope in the speed error")
FORCE_0 = StepBlock("f0", True, "kN", "the traction force F = f0 + fu u + fv ev at the plan: constant")
FORCE_U = StepBlock("fu", True, "kN per m/s^2", "the traction force's slope in the acceleration")
FORCE_V = StepBlock("fv", True, "kN per m/s", "the traction force's slope in the speed error")
CURRENT_0 = StepBlock("i0", True, "A", "the battery current I_b = i0 + i1 P_b + is SOC_k at the plan: constant")
CURRENT_PB = StepBlock("i1", True, "A/kW", "the battery current's slope in the battery power")
CURRENT_SOC = StepBlock("is", True, "A", "the battery current's slope in the step's starting SOC (0 at k = 0)")
WEIGHT_1 = StepBlock("w1", False, "1", "alpha1 + regularisation: the tracking weight", weight=True)
WEIGHT_2 = StepBlock("w2", False, "1", "alpha2 + regularisation: the fuel weight", weight=True)
WEIGHT_3 = StepBlock("w3", False, "1", "alpha3 + regularisation: the SOC weight", weight=True)
PLAN_CURRENT = StepBlock("ib", True, "A", "the battery current at the plan (read by the wear model)", parameter=False)

COMMON_BLOCKS: tuple[StepBlock, ...] = (
    SPEED_ERROR_0,
    DISTANCE_ERROR_0,
    SOC_0,
    REF_SPEED_CHANGE,
    REF_SPEED_NEXT,
    MOTORING_0,
    MOTORING_U,
    MOTORING_V,
    FORCE_0,
    FORCE_U,
    FORCE_V,
    CURRENT_0,
    CURRENT_PB,
    CURRENT_SOC,
    WEIGHT_1,
    WEIGHT_2,
    WEIGHT_3,
    PLAN_CURRENT,
)
"""The horizon problem's own blocks, in the compiled order."""


def ordered_blocks(*contributions: tuple[StepBlock, ...]) -> tuple[StepBlock, ...]:
    """:data:`COMMON_BLOCKS` and each contribution in turn, the QP's parameters first (each group in its own order),
    then the values only a contributor reads."""
    blocks = [b for group in (COMMON_BLOCKS, *contributions) for b in group]
    return tuple([b for b in blocks if b.parameter] + [b for b in blocks if not b.parameter])


def new_step_values(blocks: tuple[StepBlock, ...], horizon: int) -> StepValues:
    """Zeroed step values of ``blocks`` (:func:`ordered_blocks`) for a horizon of ``horizon`` steps."""
    return StepValues(blocks, horizon)
