"""The 19 measurements of Table 1 of Zeng, Fu and Chao (2017): names and order.

Every (..., 19) array in jaxbody follows MEASUREMENT_NAMES. Lengths are in
millimetres, weight in kilograms. The API and the CLI take a name in any case
and with '-' or ' ' for '_' (:func:`measurement_name`): 'Height' is height.
"""

from __future__ import annotations

import difflib

__all__ = ["MEASUREMENT_NAMES", "LENGTH_NAMES", "N_MEASUREMENTS", "WEIGHT", "unit_of", "DISPLAY_NAMES",
           "canonical_name", "measurement_name"]

#: The 19 measurements of Table 1 of Zeng, Fu and Chao (2017), in this order
#: everywhere in jaxbody (arrays of shape (..., 19) follow it).
MEASUREMENT_NAMES: tuple[str, ...] = (
    "weight",
    "height",
    "neck",
    "chest",
    "belly_button_waist",
    "gluteal_hip",
    "neck_shoulder_elbow_wrist",
    "crotch_knee_floor",
    "across_back_shoulder_neck",
    "neck_to_gluteal_hip",
    "natural_waist",
    "maximum_hip",
    "natural_waist_rise",
    "shoulder_to_midhand",
    "upper_arm",
    "wrist",
    "outer_natural_waist_to_floor",
    "knee",
    "maximum_thigh",
)
#: Each measurement as people write it (Table 1's wording), for labels.
DISPLAY_NAMES: dict[str, str] = {
    "weight": "Weight",
    "height": "Height",
    "neck": "Neck",
    "chest": "Chest",
    "belly_button_waist": "Belly-button waist",
    "gluteal_hip": "Gluteal hip",
    "neck_shoulder_elbow_wrist": "Neck-shoulder-elbow-wrist",
    "crotch_knee_floor": "Crotch-knee-floor",
    "across_back_shoulder_neck": "Across back shoulder-neck",
    "neck_to_gluteal_hip": "Neck to gluteal hip",
    "natural_waist": "Natural waist",
    "maximum_hip": "Maximum hip",
    "natural_waist_rise": "Natural waist rise",
    "shoulder_to_midhand": "Shoulder to mid-hand",
    "upper_arm": "Upper arm",
    "wrist": "Wrist",
    "outer_natural_waist_to_floor": "Outer natural waist to floor",
    "knee": "Knee",
    "maximum_thigh": "Maximum thigh",
}
#: The 18 measurements that are lengths (mm); ``weight`` (kg) is the other one.
LENGTH_NAMES: tuple[str, ...] = MEASUREMENT_NAMES[1:]
N_MEASUREMENTS = len(MEASUREMENT_NAMES)
WEIGHT = MEASUREMENT_NAMES.index("weight")


def unit_of(name: str) -> str:
    """The API unit of a measurement: "kg" for weight, "mm" for the lengths."""
    return "kg" if name == "weight" else "mm"


def canonical_name(name: str) -> str:
    """A measurement name as jaxbody spells it, not checked: lower case, '_' for '-' and ' ' ('Belly-button waist'
    -> 'belly_button_waist'), so that the API and the CLI take the same spellings."""
    return name.strip().lower().replace("-", "_").replace(" ", "_")


def measurement_name(name: str) -> str:
    """The measurement a name means (any case, '-' or ' ' for '_'), or a ValueError suggesting the closest one."""
    key = canonical_name(name)
    if key in MEASUREMENT_NAMES:
        return key
    # Compared in jaxbody's spelling, so 'HIEGHT' is offered 'height', not whichever name shares its capitals.
    close = difflib.get_close_matches(key, MEASUREMENT_NAMES, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    raise ValueError(f"unknown measurement {name!r}{hint}; known names: {', '.join(MEASUREMENT_NAMES)}")
