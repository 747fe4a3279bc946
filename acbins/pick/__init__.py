"""The GoNet paper's picking experiments (its Table III) in simulation: ``acbins pick``.

A scene (:mod:`~acbins.pick.scene`: table or shelf around the object's resting pose), the
environment-collision filter (:mod:`~acbins.pick.envcollide`), the collision-free bins
(:mod:`~acbins.pick.freebins`), the side camera and its segmentation (:mod:`~acbins.pick.camera`),
the Franka Panda arm and its IK (:mod:`~acbins.pick.arm`), the execution in MuJoCo
(:mod:`~acbins.pick.execute`), the methods (:mod:`~acbins.pick.methods`), one object's trials
(:mod:`~acbins.pick.trial`) and the report (:mod:`~acbins.pick.report`). The staged job is
:mod:`acbins.pipeline.pick`."""
