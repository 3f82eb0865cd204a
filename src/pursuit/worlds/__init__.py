"""Worlds beside the model's own (:mod:`pursuit.model.world`): the iCub's eye in MuJoCo
(:mod:`.icub`) and real or synthetic video (:mod:`.video`). The Gymnasium environment is
:mod:`pursuit.envs`, where Gymnasium users look for it."""
