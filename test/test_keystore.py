"""The SROS2 keystore script: layout, signatures, least-privilege permissions."""

from pathlib import Path
import shutil
import subprocess
import xml.etree.ElementTree as ElementTree

import pytest

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / 'scripts' / 'make_keystore.sh'
ENCLAVE_FILES = {'cert.pem', 'key.pem', 'identity_ca.cert.pem', 'permissions_ca.cert.pem',
                 'governance.p7s', 'permissions.xml', 'permissions.p7s'}

pytestmark = [pytest.mark.faults,
              pytest.mark.skipif(shutil.which('openssl') is None, reason='needs openssl')]


@pytest.fixture(scope='module')
def keystore(tmp_path_factory):
    """Make a keystore for three robots once."""
    path = tmp_path_factory.mktemp('keystore') / 'ks'
    subprocess.run(['bash', str(SCRIPT), str(path), '3'], check=True, capture_output=True,
                   timeout=120)
    return path


def openssl(*args):
    return subprocess.run(['openssl', *args], capture_output=True, text=True, timeout=30)


def topics(permissions: Path, kind: str):
    root = ElementTree.parse(permissions).getroot()
    return {t.text for t in root.find(f'.//{kind}').iter('topic')}


def test_layout_is_the_sros2_one(keystore):
    for name in ('ca', 'identity_ca', 'permissions_ca'):
        assert (keystore / 'public' / f'{name}.cert.pem').is_file()
        assert (keystore / 'private' / f'{name}.key.pem').is_file()
    assert (keystore / 'enclaves' / 'governance.p7s').is_file()
    for enclave in ('robot1/agent', 'robot2/agent', 'robot3/agent', 'sim'):
        files = {p.name for p in (keystore / 'enclaves' / enclave).iterdir()}
        assert files == ENCLAVE_FILES, enclave
    assert not (keystore / 'enclaves' / 'robot4').exists()


def test_certificates_and_signatures_verify(keystore):
    ca = str(keystore / 'public' / 'ca.cert.pem')
    for enclave in ('robot1/agent', 'sim'):
        d = keystore / 'enclaves' / enclave
        assert openssl('verify', '-CAfile', ca, str(d / 'cert.pem')).returncode == 0
        subject = openssl('x509', '-in', str(d / 'cert.pem'), '-noout', '-subject').stdout
        assert subject.strip().endswith('/' + enclave)
        for signed in ('permissions.p7s', 'governance.p7s'):
            result = openssl('smime', '-verify', '-in', str(d / signed), '-CAfile', ca,
                             '-out', '/dev/null')
            assert result.returncode == 0, result.stderr


def test_a_tampered_permissions_file_does_not_verify(keystore, tmp_path):
    signed = (keystore / 'enclaves' / 'robot1' / 'agent' / 'permissions.p7s').read_text()
    tampered = tmp_path / 'permissions.p7s'
    tampered.write_text(signed.replace('rt/robot1/cmd_vel', 'rt/robot2/cmd_vel'))
    result = openssl('smime', '-verify', '-in', str(tampered), '-CAfile',
                     str(keystore / 'public' / 'ca.cert.pem'), '-out', '/dev/null')
    assert result.returncode != 0


def test_each_agent_may_publish_only_its_own_topics(keystore):
    for i in (1, 2, 3):
        permissions = keystore / 'enclaves' / f'robot{i}' / 'agent' / 'permissions.xml'
        published = topics(permissions, 'publish')
        subscribed = topics(permissions, 'subscribe')
        own = {t for t in published if t.startswith('rt/robot') or t.startswith('rr/robot')}
        assert own and all(t.split('/')[1] == f'robot{i}' for t in own), own
        assert f'rt/robot{i}/cmd_vel' in published
        assert 'rt/clock' not in published
        assert {f'rt/robot{i}/odom', f'rt/robot{i}/scan', 'rt/robot*/consensus/pose',
                'rt/clock'} <= subscribed
        assert not any(t.endswith('/cmd_vel') for t in subscribed)
        root = ElementTree.parse(permissions).getroot()
        assert root.find('.//default').text == 'DENY'
        assert root.find('.//subject_name').text == f'CN=/robot{i}/agent'


def test_the_simulator_may_not_drive_nor_pose_as_an_agent(keystore):
    permissions = keystore / 'enclaves' / 'sim' / 'permissions.xml'
    published = topics(permissions, 'publish')
    assert 'rt/clock' in published
    assert not any('cmd_vel' in t or 'consensus' in t for t in published)


def test_refuses_to_overwrite_and_bad_arguments(keystore, tmp_path):
    again = subprocess.run(['bash', str(SCRIPT), str(keystore)], capture_output=True,
                           text=True, timeout=60)
    assert again.returncode == 2 and 'refusing' in again.stderr
    target = str(tmp_path / 'new')
    for argv in ([], [target, 'many'], [target, '3', '--days'], [target, '0']):
        result = subprocess.run(['bash', str(SCRIPT), *argv], capture_output=True,
                                text=True, timeout=60)
        assert result.returncode == 2
    assert not (tmp_path / 'new').exists()
