"""VXA export of a closed-loop (neural) robot, in the authors' format
(cppn/mainSoftbotTwoNetworks_neuralNet.py: numSynapses and SynapseWeights layers)."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import torch

import torchsoft as ts


def test_a_neural_robot_writes_its_synapses_as_the_authors_layers(tmp_path):
    g = torch.Generator().manual_seed(0)
    material = torch.zeros(1, 3, 2, 4, dtype=torch.long)
    material[0, :, :, 1:3] = 2  # the empty bottom layer is dropped
    material[0, 0, 0, 1] = 1
    w = torch.randint(-1, 2, (1, 3, 2, 4, 16), generator=g).float()
    robots = ts.Robots(material=material, phase=torch.zeros(material.shape),
                       frequency=torch.full((1,), 10.0), synapses=w)
    root = ET.parse(ts.save_vxa(tmp_path / "n.vxa", robots)).getroot()
    structure = root.find("VXC/Structure")
    assert structure.findtext("numSynapses") == "16"
    assert structure.find("PhaseOffset") is None
    assert float(root.findtext("Environment/Thermal/TempPeriod")) == 0.1
    layers = structure.findall("SynapseWeights/Layer")
    assert len(layers) == len(structure.findall("Data/Layer")) == 3
    for k, layer in enumerate(layers):  # z = k + 1 of the grid
        values = [float(v) for v in layer.text.split(",") if v.strip()]
        assert len(values) == 3 * 2 * 16
        for y in range(2):
            for x in range(3):
                cell = x + 3 * y  # the simulator's index k of the layer
                assert values[16 * cell:16 * cell + 16] == w[0, x, y, k + 1].tolist()


def test_a_phase_robot_keeps_its_phase_offsets_and_no_synapses(tmp_path):
    robots = ts.Robots(material=torch.full((1, 2, 2, 2), 2), phase=torch.zeros(1, 2, 2, 2),
                       frequency=torch.full((1,), 5.0))
    structure = ET.parse(ts.save_vxa(tmp_path / "p.vxa", robots)).getroot().find("VXC/Structure")
    assert structure.find("numSynapses") is None and structure.find("SynapseWeights") is None
    assert len(structure.findall("PhaseOffset/Layer")) == 2
