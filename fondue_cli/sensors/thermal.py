r"""The pot's heat model: what the simulated thermometer reads (thesis 4.2.1, 4.2.3).

One lumped thermal mass — the caquelon and its content at one temperature T — heated by the
burner while the pot stands on it and losing heat to the room::

    C(t) dT/dt = eta P_burner [on burner] - k (T - T_ambient),
    C = m_pot c_pot + m_wine c_wine + m_cheese c_cheese

Adding a content at temperature T_in mixes instantly (energy balance):
T' = (C T + m c T_in) / (C + m c). Melting the cheese takes its latent heat L_cheese per kg
from the mix as it warms through the melting range, which is what makes the second heating
of a fondue slower than the first. The integration is exact between events (a linear ODE
with constant coefficients), so a 10-minute wait can be fast-forwarded in one call.

Default numbers: a 1.5 kg ceramic caquelon (c = 850 J/kg/K), white wine as water-like
(c = 3900 J/kg/K, density 0.99 kg/l), fondue cheese (c = 2500 J/kg/K, latent 30 kJ/kg over
30-60 degrees C), a 1 kW burner at 50 % efficiency, k = 3 W/K to the room at 20 degrees C: 1.4 dl
of wine warms to 73 degrees C in about 4 minutes; 400 g of cheese drop the mix to 54 degrees C,
which then takes 2.5 more minutes to reach 73 degrees C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

WINE_DENSITY = 0.99  # kg / l


@dataclass
class Content:
    """A substance in the pot: mass (kg) and specific heat (J/kg/K)."""

    mass: float
    c: float


@dataclass
class PotThermalModel:
    """Temperature of a pot and its content over (simulated) time."""

    pot_mass: float = 1.5  # kg
    pot_c: float = 850.0  # J/kg/K, ceramic
    burner_power: float = 1000.0  # W
    efficiency: float = 0.5  # fraction of the burner's power that reaches the pot
    loss: float = 3.0  # W/K to the room
    ambient: float = 20.0  # degrees C
    temperature: float = 20.0  # degrees C, now
    on_burner: bool = True
    cheese_latent: float = 30e3  # J/kg, spread over the melting range
    melt_range: tuple[float, float] = (30.0, 60.0)  # degrees C
    contents: dict[str, Content] = field(default_factory=dict)
    time: float = 0.0  # s of simulated time

    @property
    def heat_capacity(self) -> float:
        """C in J/K (the effective one, with melting, is :meth:`_capacity`)."""
        return self.pot_mass * self.pot_c + sum(x.mass * x.c for x in self.contents.values())

    def _capacity(self, T: float) -> float:
        C = self.heat_capacity
        cheese = self.contents.get("cheese")
        lo, hi = self.melt_range
        if cheese is not None and lo <= T < hi:
            C += cheese.mass * self.cheese_latent / (hi - lo)
        return C

    def add(self, name: str, mass: float, c: float, temperature: float | None = None) -> None:
        """Pour ``mass`` kg of a substance (specific heat ``c``) at ``temperature`` into the pot."""
        if mass <= 0:
            return
        T_in = self.ambient if temperature is None else temperature
        C = self.heat_capacity
        self.temperature = (C * self.temperature + mass * c * T_in) / (C + mass * c)
        prev = self.contents.get(name)
        self.contents[name] = Content(mass + (prev.mass if prev else 0.0), c)

    def add_wine(self, litres: float) -> None:
        self.add("wine", litres * WINE_DENSITY, 3900.0)

    def add_cheese(self, kg: float) -> None:
        self.add("cheese", kg, 2500.0)

    def advance(self, seconds: float) -> float:
        """Let ``seconds`` of simulated time pass; returns the new temperature.

        Between the breakpoints of the effective heat capacity (the melting range) the ODE
        is linear with constant coefficients, T(t) = T_eq + (T0 - T_eq) exp(-k t / C), and is
        integrated exactly, so the step may be as long as a whole wait.
        """
        left = float(seconds)
        while left > 0:
            T = self.temperature
            C = self._capacity(T)
            heat = self.efficiency * self.burner_power if self.on_burner else 0.0
            T_eq = self.ambient + heat / self.loss
            tau = C / self.loss
            # the next breakpoint in the direction of travel, if any
            bounds = [b for b in self.melt_range if (b - T) * (T_eq - T) > 0 and abs(b - T) > 1e-12]
            target = min(bounds, key=lambda b: abs(b - T)) if bounds else None
            if target is not None and "cheese" in self.contents:
                # time to reach the breakpoint: (target - T_eq) = (T - T_eq) exp(-dt / tau)
                dt = -tau * math.log((target - T_eq) / (T - T_eq))
                if dt < left:
                    self.temperature = target + (1e-9 if T_eq > T else -1e-9)
                    self.time += dt
                    left -= dt
                    continue
            self.temperature = T_eq + (T - T_eq) * math.exp(-left / tau)
            self.time += left
            left = 0.0
        return self.temperature
