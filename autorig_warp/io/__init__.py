"""Reading and writing meshes and rigs."""
