"""Load-time checks of a whole SUMO setup: what would otherwise go wrong only during a run.

:func:`check_setup` needs what the backend alone does not know (the episode
horizon, the driver count), so the scenario loader calls it before any output
is written. No simulation is started; the network is read with sumolib.
"""

from __future__ import annotations

import math

from quicr_traffic.errors import ConfigError
from quicr_traffic.sumo import layout
from quicr_traffic.sumo.config import SumoConfig
from quicr_traffic.sumo.network import RouteInfo, read_route

#: Bound on a vehicle's speed as a multiple of its lane's limit: SUMO's default
#: car draws its speed factor from normc(1, 0.1, 0.2, 2), and 1.3 is its mean
#: plus three standard deviations.
SPEED_FACTOR_BOUND = 1.3


def check_setup(config: SumoConfig, *, roads: int, drivers: int, horizon: int) -> RouteInfo:
    """Check that the episodes of a scenario fit on its network, before SUMO runs.

    The route must have room for the vehicles at 10 m per vehicle and lane, on
    average: agents spread over the ``roads`` lanes and background vehicles over
    every passenger lane. On an open route the vehicle placed furthest along (at
    the end of the start region, grown to that average load) must not reach the
    route's end within ``horizon`` decisions at :data:`SPEED_FACTOR_BOUND` times
    the fastest road's speed limit; a closed route (a ring) is exempt.

    Args:
        config: The backend configuration (network, route, timing, traffic).
        roads: Number of roads ``m``.
        drivers: The largest number of agent vehicles a run uses.
        horizon: Decisions per episode ``T``.

    Returns:
        The checked route.

    Raises:
        ConfigError: the network or route fails :func:`read_route`, vehicles would
            drive off the route's end, or the vehicles do not fit.
    """
    route = read_route(config.network, config.route, roads=roads)
    per_lane = math.floor(route.length / layout.SLOT)
    lanes = len(route.passenger_lanes)
    load = drivers / roads + (config.background_vehicles / lanes if lanes else math.inf)
    if load > per_lane:
        key = "background_vehicles" if config.background_vehicles else "drivers"
        raise ConfigError(
            f"{key}: {drivers} agents on {roads} lanes and {config.background_vehicles} background vehicles "
            f"on {lanes} lanes need {load:.1f} places per lane, but the {route.length:.0f} m route holds "
            f"{per_lane} vehicles per lane ({layout.SLOT:g} m each)"
        )
    if not route.closed:
        # The start region grows to fit a crowded lane (layout.required_length); the
        # mean load per lane is the least it grows to.
        region = max(min(config.start_region, route.length), math.ceil(load) * layout.SLOT)
        speed = route.max_speed(roads)
        reach = region + horizon * config.decision_interval * speed * SPEED_FACTOR_BOUND
        if reach > route.length:
            raise ConfigError(
                f"route: vehicles would drive off the end: {route.length:.0f} m of route {list(route.edge_ids)} "
                f"is less than the {region:.0f} m start region plus {horizon} decisions x "
                f"{config.decision_interval:g} s at up to {SPEED_FACTOR_BOUND:g} x {speed:g} m/s "
                f"({reach:.0f} m); use a longer route, a closed one (a ring), or fewer or shorter decisions"
            )
    return route
