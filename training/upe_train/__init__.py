"""upe training package: BVH reading, the 52-joint anchor, datasets, models, training.

Conventions shared with the C++ runtime (include/upe/rotation.hpp, include/upe/motion.hpp):
metres, right-handed, Y up, the character faces +Z, +X is the character's left.
"""
