"""What every module of wingflap.ssp shares: the SSP 1.0 namespaces, the errors, the SSD reader."""

from __future__ import annotations

import zipfile
from pathlib import Path

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NSMAP = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS}

SI_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


class SspError(Exception):
    """An SSP that cannot be written or run; the message names the culprit."""


class SspNote(UserWarning):
    """Something of the scenario the SSP archive does not carry (the message says what)."""


def read_ssd(path: Path):
    """The root element of an SSP's SystemStructure.ssd (a .ssp archive, a folder or the .ssd)."""
    from lxml import etree

    path = Path(path)
    try:
        if path.suffix == ".ssp":
            with zipfile.ZipFile(path) as z:
                return etree.fromstring(z.read("SystemStructure.ssd"))
        ssd = path / "SystemStructure.ssd" if path.is_dir() else path
        return etree.parse(str(ssd)).getroot()
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError) as e:
        raise SspError(f"cannot read the SystemStructure.ssd of {path}: {e}") from None
