"""Speed and accuracy benchmarks of twirl (not part of the installed package)."""
