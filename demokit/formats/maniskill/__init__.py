"""The ManiSkill trajectory format (``.h5`` + ``.json``): ``detect``, ``read``, ``write``."""
