# expect: 2:10: include: include cycle: plans/invalid/include-cycle.yaml -> plans/invalid/cycle-part.yaml -> plans/invalid/include-cycle.yaml
isoplan: 1
standard: ISO 18646-2:2024
include: cycle-part.yaml
name: include cycle
tests: {mapping: {}}
