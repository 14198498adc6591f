# Machine-local overrides (gitignored copies welcome); empty by default.
{}
