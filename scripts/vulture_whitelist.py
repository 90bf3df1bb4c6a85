"""Names ``vulture demokit scripts/vulture_whitelist.py --min-confidence 80`` (scripts/test.sh) would report as
unused that an interface needs. ``vulture demokit --min-confidence 80 --make-whitelist`` lists the candidates."""

# ruff: noqa
exc, tb  # __exit__(self, *exc) and __exit__(self, exc_type, exc, tb) of the context managers
generator, noise  # the signature of the diffusion scheduler's sample() that evaluation/policy.py replaces
refresh  # tqdm's set_postfix_str(s, refresh) (progress.py)
