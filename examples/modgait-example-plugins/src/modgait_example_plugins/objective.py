"""``example-distance-minus-energy``: the objective contract of modgait.

Contract (docs/plugins.md): the plugin object has ``fitness(record, options) -> float``
(maximised, deterministic) and optionally ``options_model``. ``record`` is what the trial
recorded (``sim.objectives.TrialRecord``): ``displacement`` (dx, dy), ``distance``,
``path`` ([t, x, y] samples), ``heading_rad``, ``initial_heading_rad``, ``energy_j``,
``max_joint_speed_rad_s``, ``flipped``, ``final_height_m``, ``settled``, ``sim_time_s``,
``duration_s``, ``mass_kg``, ``gravity_m_s2``, ``n_dofs`` and the physics' raw ``outcome``.
An unphysical trial is penalised by modgait before the objective is asked.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class DistanceMinusEnergyOptions(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    energy_weight: float = Field(0.01, ge=0.0, le=10.0, description="Metres of distance one joule costs.")
    flipped_penalty: float = Field(1.0, ge=0.0, description="Subtracted when the robot ends upside down.")


class _Plugin:
    options_model = DistanceMinusEnergyOptions
    summary = "Example plugin: distance minus a weight times the joints' work (m)."
    unit = "m"  # optional: the fitness's unit, on the dashboard's axes

    @staticmethod
    def fitness(record: Any, options: DistanceMinusEnergyOptions) -> float:
        value = record.distance - options.energy_weight * record.energy_j
        return value - (options.flipped_penalty if record.flipped else 0.0)


plugin = _Plugin()
