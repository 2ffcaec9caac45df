"""The 19 measurements of Table 1 of Zeng, Fu and Chao (2017): names and order.

Every (..., 19) array in jaxbody follows MEASUREMENT_NAMES. Lengths are in
millimetres, weight in kilograms.
"""

from __future__ import annotations

__all__ = ["MEASUREMENT_NAMES", "LENGTH_NAMES", "N_MEASUREMENTS", "WEIGHT", "unit_of", "DISPLAY_NAMES"]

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
