"""The commands of ``sc-gym`` (``sc_gym.apps.cli``): each module has ``add_arguments(parser)``,
``run(args) -> int`` and ``main(argv)``, over the library code of ``agents``; ``parser`` is the one
argument-error parser all of them use."""
