"""The via-point ablation on ride comfort from a checkout: ``python experiments/via_comfort.py ...`` (jaxwheel.apps.via_comfort)."""

from jaxwheel.apps.via_comfort import main

if __name__ == "__main__":
    main()
