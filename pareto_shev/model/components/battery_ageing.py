"""Battery ageing over years of use: a BLAST-Lite cell model on a run's SOC repeated as a daily duty.

The severity model (``battery_life``) counts the Ah a run moves; an ageing model of the calendar and cycling
mechanisms (NREL's BLAST-Lite) needs the SOC over days and years: the pack rests most of the day, and calendar
fade at the resting SOC and temperature may outweigh what shallow hybrid cycling does. :class:`BlastAgeing` names
the cell model and the duty; ``simulation.blast_ageing`` builds the duty from a run and asks BLAST-Lite.
"""

from __future__ import annotations

from dataclasses import dataclass

from pareto_shev.config.checks import check_number, check_positive
from pareto_shev.errors import ConfigError

BLAST_CELLS: tuple[str, ...] = (
    "Lfp_Gr_250AhPrismatic",
    "Lfp_Gr_SonyMurata3Ah_Battery",
    "Lmo_Gr_NissanLeaf66Ah_2ndLife_Battery",
    "NCA_GrSi_SonyMurata2p5Ah_Battery",
    "NMC_Gr_50Ah_B1",
    "NMC_Gr_50Ah_B2",
    "NMC_Gr_75Ah_A",
    "Nca_Gr_Panasonic3Ah_Battery",
    "Nmc111_Gr_Kokam75Ah_Battery",
    "Nmc111_Gr_Sanyo2Ah_Battery",
    "Nmc622_Gr_DENSO50Ah_Battery",
    "Nmc811_GrSi_LGM50_5Ah_Battery",
    "Nmc811_GrSi_LGMJ1_4Ah_Battery",
    "Nmc_Lto_10Ah_Battery",
)
"""The cell models of BLAST-Lite 1.1.1 (``blast.models.available_models()``)."""

SECONDS_PER_DAY = 86400.0


@dataclass(frozen=True, kw_only=True)
class BlastAgeing:
    """A BLAST-Lite cell model and the daily duty it ages under.

    Attributes
    ----------
    cell : the BLAST-Lite model class (one of :data:`BLAST_CELLS`); in a file ``"blast:<name>"``.
    trips_per_day : trips a day, evenly spaced over the 24 h; each starts at the run's initial SOC and the pack
        rests at the trip's final SOC until the next [-].
    ambient_temperature_c : the cell's temperature all day [degC].
    years : how long the duty is repeated [years of 365 days].
    """

    cell: str = "Lfp_Gr_SonyMurata3Ah_Battery"
    trips_per_day: int = 2
    ambient_temperature_c: float = 25.0
    years: float = 10.0

    def __post_init__(self) -> None:
        if self.cell not in BLAST_CELLS:
            raise ConfigError(
                f"battery.life.ageing_model: no BLAST-Lite cell model 'blast:{self.cell}' "
                f"(known: {', '.join(BLAST_CELLS)})"
            )
        trips = self.trips_per_day
        if isinstance(trips, bool) or not isinstance(trips, int) or trips < 1:
            raise ConfigError(f"battery.life.trips_per_day: must be an integer >= 1, got {trips!r}")
        check_number("battery.life.ambient_temperature_c", self.ambient_temperature_c, low=-273.15, open_low=True)
        check_positive("battery.life.ageing_years", self.years)

    @property
    def model_name(self) -> str:
        """The name as a file writes it (``"blast:<cell>"``)."""
        return f"blast:{self.cell}"
