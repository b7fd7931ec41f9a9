"""``jaxwheel-generate-narrow`` from a checkout: ``python experiments/generate_narrow.py ...`` (jaxwheel.apps.generate_narrow)."""

from jaxwheel.apps.generate_narrow import main

if __name__ == "__main__":
    main()
