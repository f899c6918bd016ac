"""A short scripted tour of the shield: a few scenes, their safe actions, why the others are
blocked, and the emergency action. Run: ``python -m examples.scripted_demo``."""

from __future__ import annotations

import math

import shield

SCENES: dict[str, shield.Scene] = {
    "free road, far from the crossing": shield.Scene(
        shield.Ego(8.0, 0.0),
        zones=(shield.Zone(40.0, 52.0, "main", 4.0),),
        lanes=(shield.Lane("main", 14.0, math.inf, ()),),
    ),
    "occluded crossing: a ghost at 25 m": shield.Scene(
        shield.Ego(9.0, 0.0),
        zones=(shield.Zone(12.0, 22.0, "main", 4.0),),
        lanes=(shield.Lane("main", 14.0, 25.0, ()),),
    ),
    "noisy car approaching, 3-sigma box": shield.Scene(
        shield.Ego(6.0, 0.5),
        zones=(shield.Zone(9.0, 18.0, "main", 4.0),),
        lanes=(shield.Lane("main", 14.0, 80.0, (shield.Track(35.0, 9.0, 1.0, 2.0, 4.5),)),),
    ),
    "inside the crossing, a car appears": shield.Scene(
        shield.Ego(7.0, 0.0),
        zones=(shield.Zone(-2.0, 8.0, "main", 4.0),),
        lanes=(shield.Lane("main", 14.0, 60.0, (shield.Track(20.0, 10.0, 0.5, 1.0, 4.5),)),),
    ),
    "car ahead after merging, braking possible": shield.Scene(
        shield.Ego(11.0, 1.0), front=shield.FrontVehicle(32.0, 6.0, 0.5, 1.0)
    ),
}


def main(quick: bool = False) -> None:
    config = shield.Config()
    for name, scene in SCENES.items():
        safe = shield.safe_actions(scene, config)
        print(f"\n== {name}\n   PSS: {shield.is_safe_state(scene, config)}   safe actions: {safe}")
        for jerk in config.actions:
            verdict = shield.check(scene, jerk, config)
            status = f"safe ({verdict.maneuver} holds)" if verdict.safe else "blocked"
            print(f"   jerk {jerk:+.1f} m/s^3: {status}")
            for reason in verdict.reasons:
                print(f"      - {reason}")
        if not safe:
            emergency = shield.emergency_action(scene, config)
            print(f"   emergency action: {emergency.jerk:+.2f} m/s^3 (verified: {emergency.verified})")
        if quick:
            break


if __name__ == "__main__":
    main()
