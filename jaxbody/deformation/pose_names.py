"""The names of the poses a body can be written in (:mod:`jaxbody.deformation.named_poses` sets them), importable
without JAX so the command line's help can list them."""

__all__ = ["POSES", "TRAINING_POSE"]

#: a: the training A-pose (every measurement's); t: arms straight out; relaxed: arms down; sitting: thighs level.
POSES = ("a", "t", "relaxed", "sitting")
TRAINING_POSE = "a"
