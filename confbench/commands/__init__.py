"""Command-line pieces shared by the subcommands (their arguments); the handlers are in confbench/cli.py."""
