// The translation unit that builds tests/pch.h once (the test executables reuse it).
