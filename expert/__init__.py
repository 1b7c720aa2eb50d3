"""The paper's pipeline as a scripted expert: perception, grasps, selection, base placement,
IK, motion planning and the perceive-plan-act cycle."""
