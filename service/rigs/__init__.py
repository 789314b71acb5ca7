"""Rig files in and out: readers (glTF/GLB/VRM/FBX) to a Scene, hand finding, annotation, GLB writer."""
