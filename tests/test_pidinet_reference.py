"""Our PiDiNet against the official implementation's model code on real photographs.

The reference is the official PiDiNet model file as redistributed in the `controlnet_aux`
package (controlnet_aux/pidi/model.py, by the PiDiNet authors), loaded by file path so that
none of that package's other imports are needed; it is installed without dependencies by
`scripts/install.sh --test`. The photographs are the ones shipped in matplotlib's sample data
and, when installed, scikit-image's data folder. Skipped without the official checkpoints
(../shared/pidinet/) or without the reference code.

`testbed edges predict` with each official checkpoint must write exactly the maps the official
test procedure writes (PIL RGB, ToTensor, ImageNet Normalize, fused output, uint8(255 p) PNG),
and `testbed edges compare` must say so; the converted fast path must agree to 1e-5."""
import importlib.util
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import torch
from click.testing import CliRunner
from PIL import Image

from testbed.cli.main import cli
from testbed.perception.pidinet import IMAGENET_MEAN, IMAGENET_STD, EdgeDetector

OFFICIAL_DIR = Path(__file__).resolve().parents[2] / "shared" / "pidinet"
# variant: (checkpoint, width, CDCM channels, CSAM) in the official model's own arguments
OFFICIAL = {"tiny": ("table5_pidinet-tiny.pth", 20, 8, True),
            "tiny-l": ("table5_pidinet-tiny-l.pth", 20, None, False),
            "full": ("table5_pidinet.pth", 60, 24, True)}


def _official_module():
    spec = importlib.util.find_spec("controlnet_aux")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(spec.submodule_search_locations[0]) / "pidi" / "model.py"
    if not path.is_file():
        return None
    module_spec = importlib.util.spec_from_file_location("official_pidinet_model", path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return module


def _photographs() -> list[Path]:
    photos = [Path(matplotlib.get_data_path()) / "sample_data" / "grace_hopper.jpg"]
    skimage = importlib.util.find_spec("skimage")
    if skimage is not None and skimage.submodule_search_locations:
        data = Path(skimage.submodule_search_locations[0]) / "data"
        photos += [data / n for n in ("astronaut.png", "chelsea.png", "coffee.png")]
    return [p for p in photos if p.is_file()]


OFFICIAL_CODE = _official_module() if OFFICIAL_DIR.is_dir() else None
pytestmark = pytest.mark.skipif(OFFICIAL_CODE is None,
                                reason="official checkpoints (../shared/pidinet) or reference code "
                                       "(controlnet_aux) not present")


def _official_model(variant):
    ckpt, width, dil, sa = OFFICIAL[variant]
    model = OFFICIAL_CODE.PiDiNet(width, OFFICIAL_CODE.config_model("carv4"), dil=dil, sa=sa)
    state = torch.load(OFFICIAL_DIR / ckpt, map_location="cpu", weights_only=True)["state_dict"]
    model.load_state_dict({k.replace("module.", ""): v for k, v in state.items()}, strict=True)
    return model.eval()


def _official_probability(model, path) -> np.ndarray:
    """The official test procedure up to the fused probability (H,W)."""
    x = torch.from_numpy(np.array(Image.open(path).convert("RGB"))).permute(2, 0, 1).float() / 255
    x = (x - torch.tensor(IMAGENET_MEAN)[:, None, None]) / torch.tensor(IMAGENET_STD)[:, None, None]
    with torch.no_grad():
        return torch.squeeze(model(x[None])[-1]).numpy()


def _edges(*args):
    return CliRunner().invoke(cli, ["edges", *args])


@pytest.fixture(scope="module")
def photos():
    found = _photographs()
    assert found, "matplotlib's sample photograph is missing"
    return found


@pytest.mark.parametrize("variant", list(OFFICIAL))
def test_predict_matches_official_code_on_photographs(photos, tmp_path, variant):
    model = _official_model(variant)
    photos = photos if variant != "full" else photos[:2]   # the full model is 9x Tiny's cost
    reference = tmp_path / "reference"
    reference.mkdir()
    probabilities = {}
    for p in photos:
        probabilities[p] = _official_probability(model, p)
        Image.fromarray((probabilities[p] * 255).astype(np.uint8)).save(reference / f"{p.stem}.png")

    r = _edges("predict", *map(str, photos), "--checkpoint", str(OFFICIAL_DIR / OFFICIAL[variant][0]),
               "--out", str(tmp_path / "ours"))
    assert r.exit_code == 0, r.output
    r = _edges("compare", str(tmp_path / "ours"), str(reference), "--tolerance", "0")
    assert r.exit_code == 0, r.output
    assert f"{len(photos)} of {len(photos)} edge maps agree within 0" in r.output

    # the converted model on the fast path (what the robots run), float32
    detector = EdgeDetector(variant, weights=OFFICIAL_DIR / OFFICIAL[variant][0])
    for p in photos[:2]:
        fast = detector.predict(np.array(Image.open(p).convert("RGB"))[None])[0]
        assert np.abs(fast - probabilities[p]).max() < 1e-5
    # and the photographs have edges worth comparing
    assert all(0.02 < np.mean(prob > 0.5) < 0.5 for prob in probabilities.values())


def test_compare_reports_maps_that_differ(photos, tmp_path):
    """Our shipped simulator-trained weights are not the official ones: compare must fail."""
    reference = tmp_path / "reference"
    reference.mkdir()
    model = _official_model("tiny")
    Image.fromarray((_official_probability(model, photos[0]) * 255).astype(np.uint8)).save(
        reference / f"{photos[0].stem}.png")
    assert _edges("predict", str(photos[0]), "--out", str(tmp_path / "ours")).exit_code == 0
    r = _edges("compare", str(tmp_path / "ours"), str(reference))
    assert r.exit_code == 1 and "DIFFERS" in r.output and "0 of 1 edge maps agree" in r.output
