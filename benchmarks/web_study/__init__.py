"""The human study online: participants play the adversary in their browsers, each against their
own robot (python -m benchmarks.web_study; docs/web-study.md)."""
