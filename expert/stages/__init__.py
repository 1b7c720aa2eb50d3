"""The stages of one expert episode, each a module of functions over one
:class:`~expert.context.EpisodeContext`:

* :mod:`~expert.stages.perceive`: find the target in the head camera's cloud;
* :mod:`~expert.stages.plan`: grasps, selection, IK and the motion to the pre-grasp;
* :mod:`~expert.stages.reposition`: choose a better base and ask the env to relocate;
* :mod:`~expert.stages.act`: execute a grasp, detect a failed one, recover;

and :mod:`~expert.stages.command`, the commands they send (one ``wbc_setpoint`` per env step).
:class:`expert.policy.GraspExpert` sequences them.
"""
