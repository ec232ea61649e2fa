"""The contacts top view is drawn from an episode record alone."""

import matplotlib.image

from tasks.plots import plot_contacts


def test_plot_contacts_writes_a_png_from_a_record(tmp_path):
    record = {
        "scenario": "t",
        "seed": 0,
        "outcome": "success",
        "workcell": {
            "table_center": [0.45, 0.0],
            "table_size": [1.2, 0.9],
            "table_height": 0.0,
            "region_x": [0.45, 1.0],
            "region_y": [-0.45, 0.45],
            "bin_position": [-0.1, 0.8],
            "bin_size": [0.4, 0.3, 0.15],
        },
        "coverage": {"cell_m": 0.1, "x0": 0.5, "y0": -0.4, "nx": 4, "ny": 2, "covered_hex": "f0"},
        "contacts": [
            {"point": [0.6, 0.0, 0.1], "segment": [[0.6, -0.05, 0.1], [0.6, 0.05, 0.1]], "cluster": 0}
        ],
        "hypotheses": [{"name": "h0", "position": [0.62, 0.0], "size": [0.06, 0.06], "shape": "cylinder"}],
        "objects": [
            {
                "name": "can",
                "shape": "cylinder",
                "footprint_m": [0.07, 0.07],
                "initial_position": [0.63, 0.0, 0.1],
            }
        ],
    }
    path = plot_contacts(record, tmp_path / "contacts.png")
    image = matplotlib.image.imread(path)
    assert image.shape[0] > 300 and image.shape[1] > 300
    assert image[..., :3].std() > 0.05  # something was drawn
