"""Run Operator -> JibCobot <-> JibController with nothing but fmpy and numpy.

Started by tests/test_fmu_isolation.py in a virtual environment in which only fmpy
(with its own dependencies) and numpy are importable and the working tree is not on
the path. Usage: python run_jib_line.py SETUP.json RESULT.json
"""

import json
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

setup = json.load(open(sys.argv[1]))
h, steps = setup["step_size"], setup["steps"]
slaves, refs, types = {}, {}, {}
for name, component in setup["components"].items():
    md = read_model_description(component["fmu"])
    refs[name] = {v.name: v.valueReference for v in md.modelVariables}
    types[name] = {v.name: v.type for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(component["fmu"]),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    for key, value in component["parameters"].items():
        values = value if isinstance(value, list) else [value]
        names = [f"{key}[{i + 1}]" for i in range(len(values))] if isinstance(value, list) else [key]
        for variable, v in zip(names, values):
            kind = types[name][variable]
            setter = {"Real": slave.setReal, "Integer": slave.setInteger,
                      "Boolean": slave.setBoolean, "String": slave.setString}[kind]
            setter([refs[name][variable]], [v])
    slaves[name] = slave


def exchange():
    op, plant, ctrl = slaves["operator"], slaves["plant"], slaves["controller"]
    speed = op.getReal([refs["operator"]["operator_speed"]])
    plant_out = plant.getReal([refs["plant"][n] for n in ("R[1]", "R[2]", "phi[1]")])
    ctrl.setReal([refs["controller"][n] for n in ("operator_speed", "R[1]", "R[2]", "phi[1]")],
                 speed + plant_out)
    rate = ctrl.getReal([refs["controller"]["steering_rate[1]"]])
    plant.setReal([refs["plant"][n] for n in ("operator_speed", "steering_rate[1]")], speed + rate)


for slave in slaves.values():
    slave.enterInitializationMode()
exchange()
for slave in slaves.values():
    slave.exitInitializationMode()
exchange()
for k in range(steps):
    for slave in slaves.values():
        slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
    exchange()
R = slaves["plant"].getReal([refs["plant"]["R[1]"], refs["plant"]["R[2]"]])
distance = slaves["controller"].getReal([refs["controller"]["path_distance"]])[0]
for slave in slaves.values():
    slave.terminate()
    slave.freeInstance()
heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("scipy", "sympy", "control", "cobotfmi", "matplotlib"))
json.dump({"R": R, "path_distance": distance, "heavy_modules": heavy,
           "sys_path": sys.path}, open(sys.argv[2], "w"))
