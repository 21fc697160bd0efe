"""glTF 2.0 / GLB for skinned, animated assets (`RiggedAsset`): `document` (the parsed file and
its node graph), `read` (`load_gltf`), `write` (`save_gltf`, a new file) and `edit`
(`add_animation`, the user's own file with one more animation)."""
from unimate_jax.io.gltf.edit import add_animation
from unimate_jax.io.gltf.read import load_gltf, skin_joint_count
from unimate_jax.io.gltf.write import save_gltf

__all__ = ["load_gltf", "skin_joint_count", "save_gltf", "add_animation"]
