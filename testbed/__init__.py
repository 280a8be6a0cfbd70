from testbed.sim import quiet as _quiet

_quiet.install()   # PyBullet's build banner on import is noise in every command's output
