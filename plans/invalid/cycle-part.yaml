# A fragment that includes the plan that includes it (used by include-cycle.yaml).
include: include-cycle.yaml
conditions: {temperature: 20 degC}
