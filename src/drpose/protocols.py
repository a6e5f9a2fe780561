"""Facts of the public datasets that the readers (``drpose.data``), the preparation tools (``drpose.prepare``)
and the configs share: the CMU benchmark's subject split, MPI-INF-3DHP's joint names and test sequences."""

from __future__ import annotations

# The CMU benchmark's split (data/cmu/README.md): unseen people and motions at test time.
CMU_TRAIN_SUBJECTS = ("CMU35", "CMU49", "CMU02-cc", "CMU05-cc", "CMU06-cc")
CMU_TEST_SUBJECTS = ("CMU01", "CMU11", "CMU01-cc")
CMU_SUBJECTS = CMU_TRAIN_SUBJECTS + CMU_TEST_SUBJECTS
# The recipe's validation person (conf/experiment/cmu.yaml): held out of training whole, so that model
# selection and the uncertainty calibration see a person (own skeleton) and a motion (balancing on one leg)
# the model never trained on, as the test does. CMU49 is the only such subject small enough to spare (6.5%
# of the training frames); the -cc subjects share one body.
CMU_VAL_SUBJECTS = ("CMU49",)
CMU_FIT_SUBJECTS = tuple(s for s in CMU_TRAIN_SUBJECTS if s not in CMU_VAL_SUBJECTS)

# MPI-INF-3DHP's 17 joints in the order of its annotation files, and its six test sequences.
MPI3DHP_JOINTS = (
    "head_top", "neck", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist",
    "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "pelvis", "spine", "head",
)
MPI3DHP_SEQUENCES = ("TS1", "TS2", "TS3", "TS4", "TS5", "TS6")

# What ``${drpose_protocol:<name>}`` in a config resolves to (a list, as YAML would give it).
CONFIG_VALUES = {
    "cmu_train_subjects": CMU_TRAIN_SUBJECTS,
    "cmu_test_subjects": CMU_TEST_SUBJECTS,
    "cmu_val_subjects": CMU_VAL_SUBJECTS,
    "cmu_fit_subjects": CMU_FIT_SUBJECTS,
}


def config_value(name: str) -> list[str]:
    """The list named ``name`` in :data:`CONFIG_VALUES` (the ``drpose_protocol`` resolver)."""
    if name not in CONFIG_VALUES:
        raise KeyError(f"${{drpose_protocol:{name}}}: unknown name; expected one of {sorted(CONFIG_VALUES)}")
    return list(CONFIG_VALUES[name])
